/*
 * status.c — status names, descriptions, the thread-local last-error text and the OpenCL error
 * codes' names and statuses.
 */
#include <stdio.h>
#include <string.h>

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 120
#endif
#include <CL/cl.h>

#include "ckp_internal.h"

#define CKP__MSG_CAP 1024

static _Thread_local char tl_message[CKP__MSG_CAP];
static _Thread_local int32_t tl_cl_error;

typedef struct status_entry {
    ckp_status code;
    const char *name;
    const char *text;
} status_entry;

static const status_entry k_status[] = {
    {CKP_OK, "CKP_OK", "success"},
    {CKP_E_INVALID_ARG, "CKP_E_INVALID_ARG", "invalid argument"},
    {CKP_E_NOMEM, "CKP_E_NOMEM", "out of host memory"},
    {CKP_E_IO, "CKP_E_IO", "input/output error"},
    {CKP_E_FORMAT, "CKP_E_FORMAT", "malformed weight file"},
    {CKP_E_VERSION, "CKP_E_VERSION", "unsupported weight file version"},
    {CKP_E_LIMIT, "CKP_E_LIMIT", "input exceeds a documented limit"},
    {CKP_E_SCHEMA, "CKP_E_SCHEMA", "model config or tensors do not match a supported network"},
    {CKP_E_CHECKSUM, "CKP_E_CHECKSUM", "checksum mismatch"},
    {CKP_E_NUMERIC, "CKP_E_NUMERIC", "non-finite values where finite ones are required"},
    {CKP_E_UNSUPPORTED, "CKP_E_UNSUPPORTED", "not supported by this build or device"},
    {CKP_E_IMAGE, "CKP_E_IMAGE", "invalid or undecodable image"},
    {CKP_E_BBOX, "CKP_E_BBOX", "invalid bounding box"},
    {CKP_E_INTRINSICS, "CKP_E_INTRINSICS", "invalid camera intrinsics"},
    {CKP_E_PNP_TOO_FEW, "CKP_E_PNP_TOO_FEW", "too few valid correspondences for PnP"},
    {CKP_E_PNP_DEGENERATE, "CKP_E_PNP_DEGENERATE", "degenerate correspondences for PnP"},
    {CKP_E_PNP_NO_CONSENSUS, "CKP_E_PNP_NO_CONSENSUS", "RANSAC found no consensus pose"},
    {CKP_E_CL_NO_PLATFORM, "CKP_E_CL_NO_PLATFORM", "no OpenCL platform found"},
    {CKP_E_CL_NO_DEVICE, "CKP_E_CL_NO_DEVICE", "no suitable OpenCL device found"},
    {CKP_E_CL_BUILD, "CKP_E_CL_BUILD", "OpenCL kernel build failed"},
    {CKP_E_CL_RESOURCES, "CKP_E_CL_RESOURCES", "OpenCL device resources exceeded"},
    {CKP_E_CL, "CKP_E_CL", "OpenCL error"},
    {CKP_E_INTERNAL, "CKP_E_INTERNAL", "internal error"},
};

static const status_entry *find_status(ckp_status s)
{
    for (size_t i = 0; i < sizeof k_status / sizeof k_status[0]; ++i)
        if (k_status[i].code == s) return &k_status[i];
    return NULL;
}

const char *ckp_status_name(ckp_status s)
{
    const status_entry *e = find_status(s);
    return e ? e->name : "CKP_E_UNKNOWN";
}

const char *ckp_status_string(ckp_status s)
{
    const status_entry *e = find_status(s);
    return e ? e->text : "unknown status code";
}

const char *ckp_last_error_message(void)
{
    return tl_message;
}

int32_t ckp_last_cl_error(void)
{
    return tl_cl_error;
}

void ckp__clear_error(void)
{
    tl_message[0] = '\0';
    tl_cl_error = 0;
}

void ckp__set_cl_error(int32_t code)
{
    tl_cl_error = code;
}

ckp_status ckp__vfail(ckp_status s, const char *fmt, va_list ap)
{
    vsnprintf(tl_message, sizeof tl_message, fmt, ap);
    return s;
}

ckp_status ckp__fail(ckp_status s, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    ckp__vfail(s, fmt, ap);
    va_end(ap);
    return s;
}

void ckp__error_prefix(const char *fmt, ...)
{
    char prefix[256];
    char old[CKP__MSG_CAP];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(prefix, sizeof prefix, fmt, ap);
    va_end(ap);
    memcpy(old, tl_message, sizeof old);
    size_t lp = strlen(prefix);
    if (lp + 2 >= sizeof tl_message) lp = sizeof tl_message - 3;
    memcpy(tl_message, prefix, lp);
    tl_message[lp] = ':';
    tl_message[lp + 1] = ' ';
    size_t room = sizeof tl_message - lp - 3;
    size_t lo = strlen(old);
    if (lo > room) lo = room;
    memcpy(tl_message + lp + 2, old, lo);
    tl_message[lp + 2 + lo] = '\0';
}

const char *ckp__cl_error_name(int32_t c)
{
    switch (c) {
#define E(x)                                                                                       \
    case x:                                                                                        \
        return #x
        E(CL_SUCCESS);
        E(CL_DEVICE_NOT_FOUND);
        E(CL_DEVICE_NOT_AVAILABLE);
        E(CL_COMPILER_NOT_AVAILABLE);
        E(CL_MEM_OBJECT_ALLOCATION_FAILURE);
        E(CL_OUT_OF_RESOURCES);
        E(CL_OUT_OF_HOST_MEMORY);
        E(CL_PROFILING_INFO_NOT_AVAILABLE);
        E(CL_MEM_COPY_OVERLAP);
        E(CL_IMAGE_FORMAT_MISMATCH);
        E(CL_IMAGE_FORMAT_NOT_SUPPORTED);
        E(CL_BUILD_PROGRAM_FAILURE);
        E(CL_MAP_FAILURE);
        E(CL_MISALIGNED_SUB_BUFFER_OFFSET);
        E(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST);
        E(CL_COMPILE_PROGRAM_FAILURE);
        E(CL_LINKER_NOT_AVAILABLE);
        E(CL_LINK_PROGRAM_FAILURE);
        E(CL_DEVICE_PARTITION_FAILED);
        E(CL_KERNEL_ARG_INFO_NOT_AVAILABLE);
        E(CL_INVALID_VALUE);
        E(CL_INVALID_DEVICE_TYPE);
        E(CL_INVALID_PLATFORM);
        E(CL_INVALID_DEVICE);
        E(CL_INVALID_CONTEXT);
        E(CL_INVALID_QUEUE_PROPERTIES);
        E(CL_INVALID_COMMAND_QUEUE);
        E(CL_INVALID_HOST_PTR);
        E(CL_INVALID_MEM_OBJECT);
        E(CL_INVALID_IMAGE_FORMAT_DESCRIPTOR);
        E(CL_INVALID_IMAGE_SIZE);
        E(CL_INVALID_SAMPLER);
        E(CL_INVALID_BINARY);
        E(CL_INVALID_BUILD_OPTIONS);
        E(CL_INVALID_PROGRAM);
        E(CL_INVALID_PROGRAM_EXECUTABLE);
        E(CL_INVALID_KERNEL_NAME);
        E(CL_INVALID_KERNEL_DEFINITION);
        E(CL_INVALID_KERNEL);
        E(CL_INVALID_ARG_INDEX);
        E(CL_INVALID_ARG_VALUE);
        E(CL_INVALID_ARG_SIZE);
        E(CL_INVALID_KERNEL_ARGS);
        E(CL_INVALID_WORK_DIMENSION);
        E(CL_INVALID_WORK_GROUP_SIZE);
        E(CL_INVALID_WORK_ITEM_SIZE);
        E(CL_INVALID_GLOBAL_OFFSET);
        E(CL_INVALID_EVENT_WAIT_LIST);
        E(CL_INVALID_EVENT);
        E(CL_INVALID_OPERATION);
        E(CL_INVALID_GL_OBJECT);
        E(CL_INVALID_BUFFER_SIZE);
        E(CL_INVALID_MIP_LEVEL);
        E(CL_INVALID_GLOBAL_WORK_SIZE);
        E(CL_INVALID_PROPERTY);
#undef E
    case -1001:
        return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
        return "CL_UNKNOWN_ERROR";
    }
}

ckp_status ckp__cl_fail(int32_t code, const char *what)
{
    ckp_status st = CKP_E_CL;
    if (code == CL_OUT_OF_HOST_MEMORY)
        st = CKP_E_NOMEM;
    else if (code == CL_OUT_OF_RESOURCES || code == CL_MEM_OBJECT_ALLOCATION_FAILURE ||
             code == CL_INVALID_BUFFER_SIZE)
        st = CKP_E_CL_RESOURCES;
    ckp__set_cl_error(code);
    return ckp__fail(st, "%s failed: %s (%d)", what, ckp__cl_error_name(code), (int)code);
}

void ckp__escape(char *dst, size_t cap, const void *src, size_t n)
{
    static const char hex[] = "0123456789abcdef";
    const unsigned char *p = (const unsigned char *)src;
    size_t o = 0;
    if (cap == 0) return;
    for (size_t i = 0; i < n; ++i) {
        unsigned char c = p[i];
        if (c >= 0x20 && c < 0x7f && c != '\\') {
            if (o + 1 >= cap) break;
            dst[o++] = (char)c;
        } else {
            if (o + 4 >= cap) break;
            dst[o++] = '\\';
            dst[o++] = 'x';
            dst[o++] = hex[c >> 4];
            dst[o++] = hex[c & 15];
        }
    }
    dst[o] = '\0';
}
