/* test_util.h — helpers shared by the CMocka tests (include after <cmocka.h>). */
#ifndef CKP_TEST_UTIL_H
#define CKP_TEST_UTIL_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"

/* Fails the test unless `got == want` and the thread's last error message contains `needle`
 * (NULL: any message). */
static inline void expect(ckp_status got, ckp_status want, const char *needle)
{
    if (got != want || (needle && !strstr(ckp_last_error_message(), needle)))
        fail_msg("expected %s containing '%s', got %s: %s", ckp_status_name(want),
                 needle ? needle : "", ckp_status_name(got), ckp_last_error_message());
}

/* A mkstemp/mkdtemp template in $TMPDIR (default /tmp): "<dir>/<name>_XXXXXX". */
static inline void tmp_template(char *buf, size_t cap, const char *name)
{
    const char *t = getenv("TMPDIR");
    snprintf(buf, cap, "%s/%s_XXXXXX", t && *t ? t : "/tmp", name);
}

#endif
