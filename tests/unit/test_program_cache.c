/*
 * test_program_cache.c — ckp_context_params.program_cache_dir and ckp_session_warmup.
 *
 * With the demo model, in a fresh private directory:
 *   - a context built from source writes no entry until a session warms up; then exactly one
 *     ckp-program-<hash>.bin, mode 0600, appears and nothing else (no temporary file left, a
 *     file of the caller's in the directory untouched);
 *   - a second context loads it (ckp_context_program_from_cache == 1) and gives outputs
 *     byte-identical to the context built from source, before and after its own warm-up, which
 *     does not rewrite the entry;
 *   - other build options make another entry, and both stay valid;
 *   - a damaged entry (one byte flipped, truncated, group-writable, or replaced by a directory's
 *     worth of garbage) is a miss, never an error: the context builds from source with the same
 *     outputs and its warm-up rewrites a valid entry;
 *   - a missing directory or a regular file as the directory is CKP_E_IO, an empty name
 *     CKP_E_INVALID_ARG, each with a message; warm-up of NULL is CKP_E_INVALID_ARG.
 */
#define _DEFAULT_SOURCE
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "net_outs.h"
#include "test_util.h"

static void must(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

static char g_dir[256];
static float *g_x;
static net_outs g_ref;
static ckp_model_config g_cfg;

/* One context on `dir` (with `opts` as extra build options): forward pass on g_x into `o`
 * before a warm-up (so the first launches are real passes, not the warm-up's), then warm-up,
 * then a second pass that must equal the first. Returns program_from_cache. */
static int run_ctx(const char *dir, const char *opts, net_outs *o)
{
    ckp_context_params p;
    ckp_context_params_init(&p);
    p.program_cache_dir = dir;
    p.extra_build_options = opts;
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_session *s = NULL;
    must(ckp_context_create(&p, &ctx), "ckp_context_create");
    const int from_cache = ckp_context_program_from_cache(ctx);
    must(ckp_model_load_file(ctx, CKP_DEMO_MODEL, 0, &m), "ckp_model_load_file");
    must(ckp_session_create(m, &s), "ckp_session_create");
    ckp_net_outputs v = net_outs_view(o);
    must(ckp_session_run_tensor(s, g_x, 0, &v), "ckp_session_run_tensor");
    must(ckp_session_warmup(s), "ckp_session_warmup");
    net_outs again;
    assert_int_equal(net_outs_alloc(&again, &g_cfg), 0);
    ckp_net_outputs va = net_outs_view(&again);
    must(ckp_session_run_tensor(s, g_x, 0, &va), "ckp_session_run_tensor after warm-up");
    const char *d = net_outs_diff(o, &again);
    if (d) fail_msg("output %s changed after the warm-up", d);
    net_outs_free(&again);
    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    return from_cache;
}

/* The names in g_dir other than "." and ".." (the first 8 in names); returns the count. */
static int list_dir(char names[8][256])
{
    DIR *d = opendir(g_dir);
    assert_non_null(d);
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
        if (n < 8) snprintf(names[n], sizeof names[n], "%s", e->d_name);
        ++n;
    }
    closedir(d);
    return n;
}

/* The path of the one cache entry in g_dir (there must be exactly one: with several, the
 * directory's order would decide which). */
static void entry_path(char *out, size_t cap)
{
    char names[8][256];
    const int n = list_dir(names);
    int found = 0;
    out[0] = '\0';
    for (int i = 0; i < n && i < 8; ++i)
        if (!strncmp(names[i], "ckp-program-", 12))
            snprintf(out, cap, "%s/%.200s", g_dir, names[i]), ++found;
    assert_int_equal(found, 1);
}

/* Removes every cache entry from g_dir. */
static void remove_entries(void)
{
    char names[8][256], p[600];
    const int n = list_dir(names);
    for (int i = 0; i < n && i < 8; ++i)
        if (!strncmp(names[i], "ckp-program-", 12)) {
            snprintf(p, sizeof p, "%s/%.200s", g_dir, names[i]);
            assert_int_equal(unlink(p), 0);
        }
}

static int count_entries(void)
{
    char names[8][256];
    const int n = list_dir(names);
    int k = 0;
    for (int i = 0; i < n && i < 8; ++i) {
        assert_null(strstr(names[i], ".tmp")); /* no temporary file left behind */
        k += !strncmp(names[i], "ckp-program-", 12);
    }
    return k;
}

static void expect_same(const net_outs *o, const char *what)
{
    const char *d = net_outs_diff(&g_ref, o);
    if (d) fail_msg("%s: output %s differs from the program built from source", what, d);
}

static int setup(void **state)
{
    (void)state;
    tmp_template(g_dir, sizeof g_dir, "ckp_pcache");
    assert_non_null(mkdtemp(g_dir)); /* mode 0700 */
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    must(ckp_context_create(NULL, &ctx), "ckp_context_create");
    must(ckp_model_load_file(ctx, CKP_DEMO_MODEL, 0, &m), "ckp_model_load_file");
    must(ckp_model_get_config(m, &g_cfg), "ckp_model_get_config");
    const size_t n = 3u * g_cfg.input_size * g_cfg.input_size;
    g_x = (float *)malloc(n * sizeof *g_x);
    assert_non_null(g_x);
    uint32_t r = 3;
    net_random_input(g_x, n, &r);
    ckp_session *s = NULL;
    must(ckp_session_create(m, &s), "ckp_session_create");
    assert_int_equal(net_outs_alloc(&g_ref, &g_cfg), 0);
    ckp_net_outputs v = net_outs_view(&g_ref);
    must(ckp_session_run_tensor(s, g_x, 0, &v), "reference pass");
    assert_int_equal(ckp_context_program_from_cache(ctx), 0); /* no directory named */
    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    char names[8][256], p[600];
    const int n = list_dir(names);
    for (int i = 0; i < n && i < 8; ++i) {
        snprintf(p, sizeof p, "%s/%.200s", g_dir, names[i]);
        unlink(p);
    }
    rmdir(g_dir);
    free(g_x);
    net_outs_free(&g_ref);
    return 0;
}

static void test_written_after_warmup_then_loaded(void **state)
{
    (void)state;
    char mine[512];
    snprintf(mine, sizeof mine, "%s/notes.txt", g_dir); /* the caller's own file */
    FILE *f = fopen(mine, "w");
    assert_non_null(f);
    fputs("keep me\n", f);
    fclose(f);

    /* built from source; nothing written before the warm-up */
    ckp_context_params p;
    ckp_context_params_init(&p);
    p.program_cache_dir = g_dir;
    ckp_context *ctx = NULL;
    must(ckp_context_create(&p, &ctx), "ckp_context_create");
    assert_int_equal(ckp_context_program_from_cache(ctx), 0);
    assert_int_equal(count_entries(), 0);
    ckp_context_free(ctx);

    net_outs o;
    assert_int_equal(net_outs_alloc(&o, &g_cfg), 0);
    assert_int_equal(run_ctx(g_dir, NULL, &o), 0);
    expect_same(&o, "built from source with a cache directory");
    assert_int_equal(count_entries(), 1);
    char e[512];
    entry_path(e, sizeof e);
    struct stat sb;
    assert_int_equal(stat(e, &sb), 0);
    assert_int_equal(sb.st_mode & 0777, 0600);
    const time_t written = sb.st_mtime;
    const ino_t ino = sb.st_ino;

    assert_int_equal(run_ctx(g_dir, NULL, &o), 1);
    expect_same(&o, "loaded from the cache");
    assert_int_equal(stat(e, &sb), 0); /* a loaded entry is not rewritten */
    assert_true(sb.st_ino == ino && sb.st_mtime == written);

    /* other build options: another entry; both load */
    net_outs o8;
    assert_int_equal(net_outs_alloc(&o8, &g_cfg), 0);
    assert_int_equal(run_ctx(g_dir, "-DCKP_UTIL_VEC=8", &o8), 0);
    assert_int_equal(count_entries(), 2);
    assert_int_equal(run_ctx(g_dir, "-DCKP_UTIL_VEC=8", &o8), 1);
    expect_same(&o8, "other build options, from the cache");
    assert_int_equal(run_ctx(g_dir, NULL, &o), 1);
    net_outs_free(&o8);
    net_outs_free(&o);

    char buf[16] = "";
    f = fopen(mine, "r");
    assert_non_null(f);
    assert_non_null(fgets(buf, sizeof buf, f));
    fclose(f);
    assert_string_equal(buf, "keep me\n");
}

typedef enum damage { FLIP, TRUNCATE, GROUP_WRITABLE, GARBAGE } damage;

static void damage_entry(const char *e, damage how)
{
    struct stat sb;
    assert_int_equal(stat(e, &sb), 0);
    if (how == GROUP_WRITABLE) {
        assert_int_equal(chmod(e, 0620), 0);
        return;
    }
    FILE *f = fopen(e, how == GARBAGE ? "wb" : "r+b");
    assert_non_null(f);
    if (how == FLIP) {
        assert_int_equal(fseek(f, (long)(sb.st_size / 2), SEEK_SET), 0);
        const int c = fgetc(f);
        assert_int_equal(fseek(f, (long)(sb.st_size / 2), SEEK_SET), 0);
        fputc(c ^ 0x40, f);
    } else if (how == GARBAGE) {
        for (int i = 0; i < 4096; ++i)
            fputc((i * 131) & 0xff, f);
    }
    fclose(f);
    if (how == TRUNCATE) assert_int_equal(truncate(e, sb.st_size - 100), 0);
}

static void test_damaged_entry_is_a_miss(void **state)
{
    (void)state;
    const damage all[] = {FLIP, TRUNCATE, GROUP_WRITABLE, GARBAGE};
    net_outs o;
    assert_int_equal(net_outs_alloc(&o, &g_cfg), 0);
    remove_entries(); /* one entry, the default options': the one damaged below */
    assert_int_equal(run_ctx(g_dir, NULL, &o), 0);
    for (size_t k = 0; k < sizeof all / sizeof all[0]; ++k) {
        char e[512];
        entry_path(e, sizeof e);
        damage_entry(e, all[k]);
        assert_int_equal(run_ctx(g_dir, NULL, &o), 0); /* rebuilt from source */
        expect_same(&o, "after a damaged entry");
        struct stat sb; /* and rewritten by the warm-up: private, and it loads again */
        assert_int_equal(stat(e, &sb), 0);
        assert_int_equal(sb.st_mode & 0777, 0600);
        assert_int_equal(run_ctx(g_dir, NULL, &o), 1);
        expect_same(&o, "the rewritten entry");
    }
    net_outs_free(&o);
}

static void test_bad_directory(void **state)
{
    (void)state;
    ckp_context_params p;
    ckp_context_params_init(&p);
    ckp_context *ctx = NULL;
    char missing[600], file[600];
    snprintf(missing, sizeof missing, "%s/no-such-dir", g_dir);
    p.program_cache_dir = missing;
    assert_int_equal(ckp_context_create(&p, &ctx), CKP_E_IO);
    assert_null(ctx);
    assert_non_null(strstr(ckp_last_error_message(), "no-such-dir"));
    snprintf(file, sizeof file, "%s/notes.txt", g_dir);
    FILE *f = fopen(file, "a");
    assert_non_null(f);
    fclose(f);
    p.program_cache_dir = file;
    assert_int_equal(ckp_context_create(&p, &ctx), CKP_E_IO);
    assert_non_null(strstr(ckp_last_error_message(), "not a directory"));
    p.program_cache_dir = "";
    assert_int_equal(ckp_context_create(&p, &ctx), CKP_E_INVALID_ARG);
    assert_non_null(strstr(ckp_last_error_message(), "program_cache_dir"));
    assert_int_equal(ckp_session_warmup(NULL), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_context_program_from_cache(NULL), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_written_after_warmup_then_loaded),
        cmocka_unit_test(test_damaged_entry_is_a_miss),
        cmocka_unit_test(test_bad_directory),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
