/* version.c — run-time version query (compare with the header's CKP_VERSION_NUMBER). */
#include "ckp_internal.h"

uint32_t ckp_version_number(void)
{
    return (uint32_t)CKP_VERSION_NUMBER;
}

const char *ckp_version_string(void)
{
    return CKP_VERSION_STRING;
}
