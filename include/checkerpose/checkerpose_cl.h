/*
 * checkerpose_cl.h — optional OpenCL interop: use the caller's OpenCL objects.
 *
 * Include this header (instead of, or after, checkerpose.h) when the host application already
 * owns an OpenCL context and wants checkerpose to run inside it. It includes <CL/cl.h> after
 * defining CL_TARGET_OPENCL_VERSION 120 if the caller has not chosen a version.
 */
#ifndef CHECKERPOSE_CL_H
#define CHECKERPOSE_CL_H

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 120
#endif
#include <CL/cl.h>

#include "checkerpose/checkerpose.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Creates a checkerpose context on the caller's cl_context and device `d` (which must belong
 * to `c`). The program is built for `d`. checkerpose retains `c` and releases it in
 * ckp_context_free; the caller keeps its own reference. `p` may be NULL (defaults; the device
 * selection fields are ignored). Errors as ckp_context_create. */
CKP_API ckp_status ckp_context_create_from_cl(const ckp_context_params *p, cl_context c,
                                              cl_device_id d, ckp_context **out);

#ifdef __cplusplus
}
#endif

#endif /* CHECKERPOSE_CL_H */
