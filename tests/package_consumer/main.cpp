// Proves the exported package works: headers, link, a pure-C call and an OpenCL-backed call.
#include <checkerpose/checkerpose.h>

#include <cstdio>
#include <cstring>

int main()
{
    if (ckp_version_number() != CKP_VERSION_NUMBER) {
        std::fprintf(stderr, "header/library version mismatch\n");
        return 1;
    }
    if (ckp_crc32c(0, "123456789", 9) != 0xE3069283u) return 1;
    ckp_weights *w = nullptr;
    const unsigned char junk[16] = {'P', 'K', 3, 4};
    if (ckp_weights_open_memory(junk, sizeof junk, 0, &w) != CKP_E_FORMAT || w) return 1;
    ckp_context *ctx = nullptr;
    ckp_status st = ckp_context_create(nullptr, &ctx);
    if (st != CKP_OK) {
        std::fprintf(stderr, "%s: %s\n", ckp_status_name(st), ckp_last_error_message());
        return 1;
    }
    char name[256];
    ckp_context_device_name(ctx, name, sizeof name);
    std::printf("checkerpose %s consumer OK on %s\n", ckp_version_string(), name);
    ckp_context_free(ctx);
    return 0;
}
