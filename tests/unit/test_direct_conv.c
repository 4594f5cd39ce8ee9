/*
 * test_direct_conv.c — CKP_CTX_DIRECT_CONV: the official hrnet_w18 configuration (random weights,
 * ckpw_builder) keeps on the device the weight bytes of its file's float32 tensors within 0.5 %
 * (the default context, with Winograd layers, keeps more), gives the same outputs, byte for
 * byte, as a context built with -DCKP_WINO=0, and outputs close to the Winograd ones (ids: at
 * least 90 % identical; random weights leave many logits near zero).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckpw_builder.h"
#include "net_outs.h"
#include "test_util.h"

static void must(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

/* Loads f in a context of `flags` / `options`, runs x once into o; returns the weight bytes. */
static size_t run(const ckpw_file *f, uint32_t flags, const char *options, const float *x,
                  net_outs *o)
{
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_session *s = NULL;
    must(ckpw_open_model(f, flags, options, &ctx, &m), "ckpw_open_model");
    must(ckp_session_create(m, &s), "ckp_session_create");
    ckp_net_outputs v = net_outs_view(o);
    must(ckp_session_run_tensor(s, x, 0, &v), "ckp_session_run_tensor");
    const size_t bytes = ckp_model_device_bytes(m);
    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    return bytes;
}

static void test_direct_conv(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_official_config(&cfg, CKP_BACKBONE_HRNET_W18);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 11, &f), 0);
    ckp_weights *w = NULL;
    must(ckp_weights_open_memory(f.buf, f.size, 0, &w), "ckp_weights_open_memory");
    size_t tensor_bytes = 0;
    for (int32_t i = 0; i < ckp_weights_tensor_count(w); ++i) {
        ckp_tensor_info t;
        must(ckp_weights_tensor(w, i, &t), "ckp_weights_tensor");
        tensor_bytes += t.nbytes;
    }
    ckp_weights_free(w);

    const size_t nin = 3u * cfg.input_size * cfg.input_size;
    float *x = malloc(nin * sizeof(float));
    assert_non_null(x);
    uint32_t r = 3;
    net_random_input(x, nin, &r);
    net_outs wino, direct, minus_d;
    assert_int_equal(net_outs_alloc(&wino, &cfg), 0);
    assert_int_equal(net_outs_alloc(&direct, &cfg), 0);
    assert_int_equal(net_outs_alloc(&minus_d, &cfg), 0);
    const size_t b_wino = run(&f, 0, NULL, x, &wino);
    const size_t b_direct = run(&f, CKP_CTX_DIRECT_CONV, NULL, x, &direct);
    const size_t b_minus_d = run(&f, 0, "-DCKP_WINO=0", x, &minus_d);
    printf("hrnet_w18 weights on the device: Winograd %.1f MiB, direct %.1f MiB; file tensors "
           "%.1f MiB\n",
           (double)b_wino / 1048576.0, (double)b_direct / 1048576.0,
           (double)tensor_bytes / 1048576.0);
    printf("direct - file tensors: %+.1f KiB\n",
           ((double)b_direct - (double)tensor_bytes) / 1024.0);
    /* within 0.5 %: the k-NN tables, one block of zeros after each conv's weights, the block
     * padding of the linear and transposed-conv packings */
    assert_true((double)b_direct <= 1.005 * (double)tensor_bytes);
    assert_true(b_direct < b_wino);
    assert_int_equal(b_direct, b_minus_d);
    const char *what = net_outs_diff(&direct, &minus_d);
    if (what) fail_msg("CKP_CTX_DIRECT_CONV and -DCKP_WINO=0 differ in %s", what);
    size_t same = 0;
    for (size_t i = 0; i < wino.n; ++i)
        same += wino.xi[i] == direct.xi[i] && wino.yi[i] == direct.yi[i];
    printf("ids identical to the Winograd run: %.1f %%\n", 100.0 * (double)same / (double)wino.n);
    assert_true(same * 10 >= wino.n * 9);
    net_outs_free(&wino), net_outs_free(&direct), net_outs_free(&minus_d);
    free(x);
    ckpw_free(&f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_direct_conv)};
    return cmocka_run_group_tests_name("direct_conv", tests, NULL, NULL);
}
