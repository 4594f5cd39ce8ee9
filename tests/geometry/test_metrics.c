/*
 * test_metrics.c — pose-error metrics against the BOP toolkit.
 *
 * Golden data: tests/data/golden_pose_metrics.json (its path is CKP_GOLDEN_METRICS) holds 10 pose
 * pairs with the values the official bop_toolkit_lib.pose_error functions give for the pybullet
 * duck (duck.obj × 0.05 m → mm, bbox-centred; one vertex per distinct (v, vt) pair of the OBJ
 * faces, as trimesh loads it, 2277 vertices), LINEMOD K, and a continuous symmetry about z sampled
 * with 36 steps. The mesh itself is not ours to commit: it comes from the pybullet wheel
 * (CKP_DUCK_OBJ_PATH, or the CKP_DUCK_OBJ environment variable). A missing JSON or mesh is a
 * FAILURE, never a skip.
 *
 * Tolerance for golden values: |ours − bop| <= 1e-9 + 1e-9·|bop| (two independent
 * implementations of these metrics agreed to 2.3e-12 on these cases).
 *
 * Also covered: ADD-S grid search == brute force, symmetry expansion rules, AUC (hand-computed
 * cases of the official compute_auc_posecnn), pass rates, argument errors.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include <checkerpose/checkerpose.h>

#ifndef CKP_GOLDEN_METRICS
#define CKP_GOLDEN_METRICS ""
#endif
#ifndef CKP_DUCK_OBJ_PATH
#define CKP_DUCK_OBJ_PATH ""
#endif

#ifdef CKP_TEST_ALLOC_HOOKS
extern long ckp__alloc_fail_after;
extern long ckp__alloc_count;
#endif

#define GOLD_ABS 1e-9
#define GOLD_REL 1e-9

static const double k_pi = 3.14159265358979323846;

/* ============================================================================================
 * A minimal JSON reader (objects, arrays, numbers, strings, literals); enough for the golden file
 * ========================================================================================== */

typedef enum jtype { J_NULL, J_BOOL, J_NUM, J_STR, J_ARR, J_OBJ } jtype;

typedef struct jval {
    jtype type;
    double num;
    char *str;           /* J_STR */
    struct jval **items; /* J_ARR / J_OBJ values */
    char **keys;         /* J_OBJ */
    int count;
} jval;

typedef struct jparser {
    const char *p, *end;
    int error;
} jparser;

static void jskip(jparser *ps)
{
    while (ps->p < ps->end && (*ps->p == ' ' || *ps->p == '\n' || *ps->p == '\r' || *ps->p == '\t'))
        ++ps->p;
}

static char *jstring(jparser *ps)
{
    if (ps->p >= ps->end || *ps->p != '"') {
        ps->error = 1;
        return NULL;
    }
    const char *s = ++ps->p;
    while (ps->p < ps->end && *ps->p != '"')
        ps->p += (*ps->p == '\\') ? 2 : 1;
    if (ps->p >= ps->end) {
        ps->error = 1;
        return NULL;
    }
    size_t len = (size_t)(ps->p - s);
    char *out = (char *)malloc(len + 1);
    memcpy(out, s, len); /* escapes are kept verbatim: the golden keys have none */
    out[len] = '\0';
    ++ps->p;
    return out;
}

static jval *jparse(jparser *ps, int depth);

static void jpush(jval *v, jval *item, char *key)
{
    v->items = (jval **)realloc(v->items, sizeof(jval *) * (size_t)(v->count + 1));
    if (v->type == J_OBJ)
        v->keys = (char **)realloc(v->keys, sizeof(char *) * (size_t)(v->count + 1));
    v->items[v->count] = item;
    if (v->type == J_OBJ) v->keys[v->count] = key;
    ++v->count;
}

static jval *jparse(jparser *ps, int depth)
{
    jskip(ps);
    if (ps->p >= ps->end || depth > 32) {
        ps->error = 1;
        return NULL;
    }
    jval *v = (jval *)calloc(1, sizeof *v);
    char c = *ps->p;
    if (c == '{' || c == '[') {
        v->type = (c == '{') ? J_OBJ : J_ARR;
        ++ps->p;
        jskip(ps);
        if (ps->p < ps->end && *ps->p == (c == '{' ? '}' : ']')) {
            ++ps->p;
            return v;
        }
        for (;;) {
            char *key = NULL;
            if (v->type == J_OBJ) {
                jskip(ps);
                key = jstring(ps);
                jskip(ps);
                if (ps->error || ps->p >= ps->end || *ps->p != ':') {
                    ps->error = 1;
                    free(key);
                    return v;
                }
                ++ps->p;
            }
            jval *item = jparse(ps, depth + 1);
            jpush(v, item, key);
            if (ps->error) return v;
            jskip(ps);
            if (ps->p < ps->end && *ps->p == ',') {
                ++ps->p;
                continue;
            }
            if (ps->p < ps->end && *ps->p == (c == '{' ? '}' : ']')) {
                ++ps->p;
                return v;
            }
            ps->error = 1;
            return v;
        }
    }
    if (c == '"') {
        v->type = J_STR;
        v->str = jstring(ps);
        return v;
    }
    if (!strncmp(ps->p, "true", 4) || !strncmp(ps->p, "null", 4)) {
        v->type = (c == 't') ? J_BOOL : J_NULL;
        v->num = (c == 't');
        ps->p += 4;
        return v;
    }
    if (!strncmp(ps->p, "false", 5)) {
        v->type = J_BOOL;
        ps->p += 5;
        return v;
    }
    char *endp = NULL;
    v->type = J_NUM;
    v->num = strtod(ps->p, &endp);
    if (endp == ps->p) ps->error = 1;
    ps->p = endp;
    return v;
}

static void jfree(jval *v)
{
    if (!v) return;
    for (int i = 0; i < v->count; ++i) {
        jfree(v->items[i]);
        if (v->keys) free(v->keys[i]);
    }
    free(v->items);
    free(v->keys);
    free(v->str);
    free(v);
}

static const jval *jget(const jval *obj, const char *key)
{
    if (!obj || obj->type != J_OBJ) return NULL;
    for (int i = 0; i < obj->count; ++i)
        if (obj->keys[i] && !strcmp(obj->keys[i], key)) return obj->items[i];
    return NULL;
}

/* Flattens nested arrays of numbers into out[0..cap); returns the count or -1. */
static int jnumbers(const jval *v, double *out, int cap)
{
    if (!v) return -1;
    if (v->type == J_NUM) {
        if (cap < 1) return -1;
        out[0] = v->num;
        return 1;
    }
    if (v->type != J_ARR) return -1;
    int n = 0;
    for (int i = 0; i < v->count; ++i) {
        int k = jnumbers(v->items[i], out + n, cap - n);
        if (k < 0) return -1;
        n += k;
    }
    return n;
}

static char *read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long sz = ftell(f);
    fseek(f, 0, SEEK_SET);
    if (sz < 0) {
        fclose(f);
        return NULL;
    }
    char *buf = (char *)malloc((size_t)sz + 1);
    size_t got = fread(buf, 1, (size_t)sz, f);
    fclose(f);
    buf[got] = '\0';
    *len = got;
    return buf;
}

static jval *load_json(const char *path)
{
    size_t len = 0;
    char *text = read_file(path, &len);
    if (!text) return NULL;
    jparser ps = {text, text + len, 0};
    jval *v = jparse(&ps, 0);
    free(text);
    if (ps.error) {
        jfree(v);
        return NULL;
    }
    return v;
}

/* ============================================================================================
 * The duck mesh: one vertex per distinct (position index, texture index) pair of the faces
 * ========================================================================================== */

typedef struct mesh {
    double *pts; /* n × 3, mm, bbox-centred */
    int n;
} mesh;

static int load_duck(const char *path, mesh *out)
{
    size_t len = 0;
    char *text = read_file(path, &len);
    if (!text) return -1;
    double *v = NULL;
    int nv = 0, capv = 0;
    long *pairs = NULL; /* (vi, ti) packed as vi * 2^20 + ti */
    int np = 0, capp = 0;
    for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
        if (line[0] == 'v' && line[1] == ' ') {
            if (nv == capv) {
                capv = capv ? 2 * capv : 4096;
                v = (double *)realloc(v, sizeof(double) * 3 * (size_t)capv);
            }
            if (sscanf(line + 2, "%lf %lf %lf", &v[3 * nv], &v[3 * nv + 1], &v[3 * nv + 2]) != 3)
                continue;
            ++nv;
        } else if (line[0] == 'f' && line[1] == ' ') {
            char *tok = line + 2;
            while (*tok) {
                while (*tok == ' ')
                    ++tok;
                if (!*tok) break;
                long vi = strtol(tok, &tok, 10), ti = 0;
                if (*tok == '/') {
                    ++tok;
                    if (*tok != '/') ti = strtol(tok, &tok, 10);
                }
                while (*tok && *tok != ' ')
                    ++tok;
                if (np == capp) {
                    capp = capp ? 2 * capp : 16384;
                    pairs = (long *)realloc(pairs, sizeof(long) * (size_t)capp);
                }
                pairs[np++] = vi * (1L << 20) + ti;
            }
        }
    }
    free(text);
    /* Distinct pairs: shell sort, then drop repeats. */
    for (int gap = np / 2; gap > 0; gap /= 2)
        for (int i = gap; i < np; ++i) {
            long t = pairs[i];
            int j = i;
            while (j >= gap && pairs[j - gap] > t) {
                pairs[j] = pairs[j - gap];
                j -= gap;
            }
            pairs[j] = t;
        }
    int nd = 0;
    for (int i = 0; i < np; ++i)
        if (i == 0 || pairs[i] != pairs[i - 1]) pairs[nd++] = pairs[i];
    out->pts = (double *)malloc(sizeof(double) * 3 * (size_t)nd);
    out->n = nd;
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (int i = 0; i < nd; ++i) {
        long vi = pairs[i] >> 20;
        if (vi < 1 || vi > nv) {
            free(v);
            free(pairs);
            return -1;
        }
        for (int d = 0; d < 3; ++d) {
            double x = v[3 * (vi - 1) + d] * 0.05 * 1000.0; /* URDF scale 0.05 m -> mm */
            out->pts[3 * i + d] = x;
            if (x < lo[d]) lo[d] = x;
            if (x > hi[d]) hi[d] = x;
        }
    }
    for (int i = 0; i < nd; ++i)
        for (int d = 0; d < 3; ++d)
            out->pts[3 * i + d] -= 0.5 * (lo[d] + hi[d]);
    free(v);
    free(pairs);
    return 0;
}

static const char *duck_path(void)
{
    const char *env = getenv("CKP_DUCK_OBJ");
    return (env && *env) ? env : CKP_DUCK_OBJ_PATH;
}

static int close_to(double a, double b, double abs_tol, double rel_tol)
{
    return fabs(a - b) <= abs_tol + rel_tol * fabs(b);
}

/* ============================================================================================
 * Golden comparison
 * ========================================================================================== */

static void pose_from_json(const jval *R, const jval *t, ckp_pose *p)
{
    assert_int_equal(jnumbers(R, p->R, 9), 9);
    assert_int_equal(jnumbers(t, p->t, 3), 3);
}

static void test_golden(void **state)
{
    (void)state;
    const char *path = CKP_GOLDEN_METRICS;
    jval *root = load_json(path);
    if (!root) fail_msg("cannot read or parse the golden metrics '%s'", path);
    const char *dp = duck_path();
    mesh duck = {NULL, 0};
    if (!*dp || load_duck(dp, &duck) != 0)
        fail_msg("duck mesh not found ('%s'): pip install pybullet==3.2.7 and re-run cmake, or set "
                 "CKP_DUCK_OBJ",
                 dp);
    assert_int_equal(duck.n, 2277);

    /* Sanity of the mesh interpretation: diameter 96.46 mm (the BOP toolkit value). */
    double d2max = 0.0;
    for (int i = 0; i < duck.n; ++i)
        for (int j = i + 1; j < duck.n; ++j) {
            double dx = duck.pts[3 * i] - duck.pts[3 * j],
                   dy = duck.pts[3 * i + 1] - duck.pts[3 * j + 1],
                   dz = duck.pts[3 * i + 2] - duck.pts[3 * j + 2];
            double d2 = dx * dx + dy * dy + dz * dz;
            if (d2 > d2max) d2max = d2;
        }
    assert_true(close_to(sqrt(d2max), 96.46, 0.01, 0.0));

    double K[9];
    assert_int_equal(jnumbers(jget(root, "K"), K, 9), 9);
    ckp_camera cam;
    assert_int_equal(ckp_camera_from_matrix(K, &cam), CKP_OK);
    const jval *steps_v = jget(root, "sym_z_steps");
    assert_non_null(steps_v);
    int steps = (int)steps_v->num;
    /* A step giving exactly `steps` samples: ceil(pi / s) = steps. */
    double step = k_pi / (steps - 0.5);
    const double axis[3] = {0.0, 0.0, 1.0}, offset[3] = {0.0, 0.0, 0.0};
    int32_t nsym = 0;
    assert_int_equal(ckp_bop_symmetry_count(0, 1, step, &nsym), CKP_OK);
    assert_int_equal(nsym, steps);
    ckp_pose *syms = (ckp_pose *)malloc(sizeof(ckp_pose) * (size_t)nsym);
    int32_t got = 0;
    assert_int_equal(ckp_bop_symmetries(NULL, 0, axis, offset, 1, step, syms, nsym, &got), CKP_OK);
    assert_int_equal(got, nsym);

    const jval *cases = jget(root, "cases");
    assert_non_null(cases);
    assert_int_equal(cases->type, J_ARR);
    assert_int_equal(cases->count, 10);
    static const char *names[7] = {"add", "adds", "proj", "re", "te", "mssd", "mspd"};
    double worst[7] = {0};
    for (int c = 0; c < cases->count; ++c) {
        const jval *cs = cases->items[c];
        ckp_pose est, gt;
        pose_from_json(jget(cs, "R_est"), jget(cs, "t_est"), &est);
        pose_from_json(jget(cs, "R_gt"), jget(cs, "t_gt"), &gt);
        double ours[7];
        assert_int_equal(ckp_add(&est, &gt, duck.pts, duck.n, &ours[0]), CKP_OK);
        assert_int_equal(ckp_adds(&est, &gt, duck.pts, duck.n, &ours[1]), CKP_OK);
        assert_int_equal(ckp_proj_error(&est, &gt, &cam, duck.pts, duck.n, &ours[2]), CKP_OK);
        assert_int_equal(ckp_rotation_error_deg(est.R, gt.R, &ours[3]), CKP_OK);
        assert_int_equal(ckp_translation_error_mm(est.t, gt.t, &ours[4]), CKP_OK);
        assert_int_equal(ckp_mssd(&est, &gt, duck.pts, duck.n, syms, nsym, &ours[5]), CKP_OK);
        assert_int_equal(ckp_mspd(&est, &gt, &cam, duck.pts, duck.n, syms, nsym, &ours[6]), CKP_OK);
        for (int m = 0; m < 7; ++m) {
            const jval *ref = jget(cs, names[m]);
            assert_non_null(ref);
            double rel = fabs(ours[m] - ref->num) / fabs(ref->num);
            if (rel > worst[m]) worst[m] = rel;
            if (!close_to(ours[m], ref->num, GOLD_ABS, GOLD_REL))
                fail_msg("case %d %s: ours %.15g, BOP %.15g", c, names[m], ours[m], ref->num);
        }
    }
    printf("  golden (10 cases, duck %d vertices): max relative deviation", duck.n);
    for (int m = 0; m < 7; ++m)
        printf(" %s %.1e", names[m], worst[m]);
    printf("\n");
    free(syms);
    free(duck.pts);
    jfree(root);
}

/* ============================================================================================
 * ADD / ADD-S / MSSD basics
 * ========================================================================================== */

static uint64_t lcg_state = 88172645463325252ull;
static double urand(void) /* [0, 1) */
{
    lcg_state ^= lcg_state << 13;
    lcg_state ^= lcg_state >> 7;
    lcg_state ^= lcg_state << 17;
    return (double)(lcg_state >> 11) * (1.0 / 9007199254740992.0);
}

static void random_rotation(double R[9])
{
    double q[4], n = 0.0;
    for (int i = 0; i < 4; ++i) {
        q[i] = urand() - 0.5;
        n += q[i] * q[i];
    }
    n = sqrt(n);
    double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                   2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                   2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
    memcpy(R, r, sizeof r);
}

static double brute_adds(const ckp_pose *est, const ckp_pose *gt, const double *p, int n)
{
    double *pe = (double *)malloc(sizeof(double) * 3 * (size_t)n), sum = 0.0;
    for (int i = 0; i < n; ++i)
        for (int r = 0; r < 3; ++r)
            pe[3 * i + r] = est->R[3 * r] * p[3 * i] + est->R[3 * r + 1] * p[3 * i + 1] +
                            est->R[3 * r + 2] * p[3 * i + 2] + est->t[r];
    for (int i = 0; i < n; ++i) {
        double q[3], best = INFINITY;
        for (int r = 0; r < 3; ++r)
            q[r] = gt->R[3 * r] * p[3 * i] + gt->R[3 * r + 1] * p[3 * i + 1] +
                   gt->R[3 * r + 2] * p[3 * i + 2] + gt->t[r];
        for (int j = 0; j < n; ++j) {
            double dx = pe[3 * j] - q[0], dy = pe[3 * j + 1] - q[1], dz = pe[3 * j + 2] - q[2];
            double d2 = dx * dx + dy * dy + dz * dz;
            if (d2 < best) best = d2;
        }
        sum += sqrt(best);
    }
    free(pe);
    return sum / n;
}

static void test_adds_grid_exact(void **state)
{
    (void)state;
    for (int rep = 0; rep < 60; ++rep) {
        int n = 1 + (int)(urand() * 1500);
        if (rep < 3) n = rep + 1;
        double *p = (double *)malloc(sizeof(double) * 3 * (size_t)n);
        int kind = rep % 5;
        for (int i = 0; i < n; ++i) {
            double a = urand(), b = urand(), c = urand();
            switch (kind) {
            case 0:
                p[3 * i] = 80 * a - 40;
                p[3 * i + 1] = 60 * b - 30;
                p[3 * i + 2] = 50 * c - 25;
                break;
            case 1: /* sphere surface */ {
                double th = 2 * k_pi * a, z = 2 * b - 1, r = sqrt(1 - z * z);
                p[3 * i] = 40 * r * cos(th);
                p[3 * i + 1] = 40 * r * sin(th);
                p[3 * i + 2] = 40 * z;
            } break;
            case 2:
                p[3 * i] = 100 * a;
                p[3 * i + 1] = 50 * b;
                p[3 * i + 2] = 0.0;
                break; /* planar */
            case 3:
                p[3 * i] = 100 * a;
                p[3 * i + 1] = 1e-3 * b;
                p[3 * i + 2] = 0.0;
                break; /* thin */
            default:
                p[3 * i] = (double)(i % 7);
                p[3 * i + 1] = (double)(i % 3);
                p[3 * i + 2] = 1.0;
                break; /* duplicates */
            }
        }
        ckp_pose est, gt;
        random_rotation(est.R);
        random_rotation(gt.R);
        double off = (rep % 3 == 0) ? 500.0 : 5.0; /* far: most queries outside the grid */
        for (int r = 0; r < 3; ++r) {
            gt.t[r] = 100 * urand();
            est.t[r] = gt.t[r] + off * (urand() - 0.5);
        }
        double ours, ref = brute_adds(&est, &gt, p, n);
        assert_int_equal(ckp_adds(&est, &gt, p, n, &ours), CKP_OK);
        if (!close_to(ours, ref, 1e-12, 1e-12))
            fail_msg("rep %d n %d kind %d: %.17g vs %.17g", rep, n, kind, ours, ref);
        free(p);
    }
}

static void test_point_metrics_basics(void **state)
{
    (void)state;
    double p[3 * 4] = {10, 0, 0, -10, 0, 0, 0, 20, 0, 0, 0, -5};
    ckp_pose gt = {{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 500}}, est = gt;
    double v;
    assert_int_equal(ckp_add(&est, &gt, p, 4, &v), CKP_OK);
    assert_true(v == 0.0);
    est.t[0] += 3.0;
    est.t[1] += 4.0; /* pure offset of 5 mm */
    assert_int_equal(ckp_add(&est, &gt, p, 4, &v), CKP_OK);
    assert_true(close_to(v, 5.0, 1e-12, 0.0));
    assert_int_equal(ckp_adds(&est, &gt, p, 4, &v), CKP_OK);
    assert_true(v <= 5.0 + 1e-12);
    assert_int_equal(ckp_mssd(&est, &gt, p, 4, NULL, 0, &v), CKP_OK);
    assert_true(close_to(v, 5.0, 1e-12, 0.0));
    assert_int_equal(ckp_translation_error_mm(est.t, gt.t, &v), CKP_OK);
    assert_true(close_to(v, 5.0, 1e-12, 0.0));
    /* 180° about z: re = 180; swapping the two x points makes ADD-S smaller than ADD. */
    ckp_pose rz = gt;
    rz.R[0] = -1.0;
    rz.R[4] = -1.0;
    assert_int_equal(ckp_rotation_error_deg(rz.R, gt.R, &v), CKP_OK);
    assert_true(close_to(v, 180.0, 1e-9, 0.0));
    assert_int_equal(ckp_rotation_error_deg(gt.R, gt.R, &v), CKP_OK);
    assert_true(v == 0.0);
    double add, adds;
    assert_int_equal(ckp_add(&rz, &gt, p, 4, &add), CKP_OK);
    assert_int_equal(ckp_adds(&rz, &gt, p, 4, &adds), CKP_OK);
    assert_true(adds < add);
    /* The 180° rotation is a symmetry of this point set's x pair only: MSSD with it present. */
    ckp_pose syms[2] = {{{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 0}},
                        {{-1, 0, 0, 0, -1, 0, 0, 0, 1}, {0, 0, 0}}};
    double m1, m2;
    assert_int_equal(ckp_mssd(&rz, &gt, p, 4, syms, 1, &m1), CKP_OK);
    assert_int_equal(ckp_mssd(&rz, &gt, p, 4, syms, 2, &m2), CKP_OK);
    assert_true(close_to(m1, 40.0, 1e-12, 0.0));
    assert_true(m2 == 0.0);
    ckp_camera cam = {572.4114, 573.57043, 325.2611, 242.04899, 0.0};
    assert_int_equal(ckp_mspd(&rz, &gt, &cam, p, 4, syms, 2, &v), CKP_OK);
    assert_true(v == 0.0);
    assert_int_equal(ckp_proj_error(&gt, &gt, &cam, p, 4, &v), CKP_OK);
    assert_true(v == 0.0);
}

static void test_symmetries(void **state)
{
    (void)state;
    int32_t n = -1;
    assert_int_equal(ckp_bop_symmetry_count(0, 0, 0.0, &n), CKP_OK);
    assert_int_equal(n, 1);
    assert_int_equal(ckp_bop_symmetry_count(3, 0, 0.0, &n), CKP_OK);
    assert_int_equal(n, 4);
    assert_int_equal(ckp_bop_symmetry_count(0, 1, 0.01, &n), CKP_OK); /* BOP default: 315 */
    assert_int_equal(n, 315);
    assert_int_equal(ckp_bop_symmetry_count(1, 2, 0.01, &n), CKP_OK);
    assert_int_equal(n, 2 * 2 * 315);
    assert_int_equal(ckp_bop_symmetry_count(0, 1, 0.0, &n), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_bop_symmetry_count(0, 1, NAN, &n), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_bop_symmetry_count(0, 1, 1e-9, &n), CKP_E_LIMIT);
    assert_int_equal(n, 0);
    assert_int_equal(ckp_bop_symmetry_count(-1, 0, 0.0, &n), CKP_E_INVALID_ARG);

    /* Discrete: identity first, then the listed ones; 4-fold about y (the lego brick). */
    double disc[3 * 16];
    for (int k = 1; k <= 3; ++k) {
        double a = k * k_pi / 2, c = cos(a), s = sin(a);
        double m[16] = {c, 0, s, 1.5, 0, 1, 0, 0, -s, 0, c, -2.0, 0, 0, 0, 1};
        memcpy(disc + 16 * (k - 1), m, sizeof m);
    }
    ckp_pose out[8];
    int32_t got = 0;
    assert_int_equal(ckp_bop_symmetries(disc, 3, NULL, NULL, 0, 0.0, out, 8, &got), CKP_OK);
    assert_int_equal(got, 4);
    assert_true(out[0].R[0] == 1.0 && out[0].R[4] == 1.0 && out[0].R[8] == 1.0 &&
                out[0].t[0] == 0.0);
    assert_true(out[2].R[0] == disc[16] && out[2].t[0] == 1.5 && out[2].t[2] == -2.0);
    assert_int_equal(ckp_bop_symmetries(disc, 3, NULL, NULL, 0, 0.0, out, 3, &got), CKP_E_LIMIT);
    assert_int_equal(got, 0);
    double badm[16];
    memcpy(badm, disc, sizeof badm);
    badm[12] = 1.0; /* last row */
    assert_int_equal(ckp_bop_symmetries(badm, 1, NULL, NULL, 0, 0.0, out, 8, &got),
                     CKP_E_INVALID_ARG);
    memcpy(badm, disc, sizeof badm);
    badm[0] = 2.0; /* not a rotation */
    assert_int_equal(ckp_bop_symmetries(badm, 1, NULL, NULL, 0, 0.0, out, 8, &got),
                     CKP_E_INVALID_ARG);
    assert_int_equal(ckp_bop_symmetries(NULL, 1, NULL, NULL, 0, 0.0, out, 8, &got),
                     CKP_E_INVALID_ARG);

    /* Continuous with an offset: t = offset − R·offset, sample i at angle i·2π/k. */
    const double axis[3] = {0.0, 0.0, 2.0}, offset[3] = {10.0, 0.0, 5.0};
    double step = k_pi / 3.5; /* k = 4 */
    ckp_pose cs[8];
    assert_int_equal(ckp_bop_symmetries(NULL, 0, axis, offset, 1, step, cs, 8, &got), CKP_OK);
    assert_int_equal(got, 4);
    assert_true(fabs(cs[0].R[0] - 1.0) < 1e-15 && fabs(cs[0].t[0]) < 1e-15);
    /* i = 2: 180° about z: R = diag(-1,-1,1), t = (20, 0, 0) */
    assert_true(fabs(cs[2].R[0] + 1.0) < 1e-15 && fabs(cs[2].R[4] + 1.0) < 1e-15 &&
                fabs(cs[2].R[8] - 1.0) < 1e-15);
    assert_true(fabs(cs[2].t[0] - 20.0) < 1e-12 && fabs(cs[2].t[1]) < 1e-12 &&
                fabs(cs[2].t[2]) < 1e-12);
    const double zero_axis[3] = {0, 0, 0};
    assert_int_equal(ckp_bop_symmetries(NULL, 0, zero_axis, NULL, 1, step, cs, 8, &got),
                     CKP_E_INVALID_ARG);

    /* Discrete × continuous ordering: for each discrete (identity first), every sample. */
    ckp_pose mix[16];
    assert_int_equal(ckp_bop_symmetries(disc, 1, axis, NULL, 1, step, mix, 16, &got), CKP_OK);
    assert_int_equal(got, 8);
    /* mix[4] = sample 0 (identity) ∘ disc[0] */
    for (int i = 0; i < 9; ++i)
        assert_true(fabs(mix[4].R[i] - (double[]){disc[0], disc[1], disc[2], disc[4], disc[5],
                                                  disc[6], disc[8], disc[9], disc[10]}[i]) < 1e-15);
    assert_true(fabs(mix[4].t[0] - 1.5) < 1e-15);
}

/* ============================================================================================
 * AUC and pass rates
 * ========================================================================================== */

static void test_auc(void **state)
{
    (void)state;
    double v;
    const double a[] = {10, 20, 30, 200}; /* official: 0.675 */
    assert_int_equal(ckp_auc_posecnn(a, 4, 100.0, &v), CKP_OK);
    assert_true(close_to(v, 0.675, 1e-15, 1e-14));
    const double b[] = {0, 0, 50}; /* zeros and the final segment: 1.0 */
    assert_int_equal(ckp_auc_posecnn(b, 3, 100.0, &v), CKP_OK);
    assert_true(close_to(v, 1.0, 1e-15, 1e-14));
    const double c[] = {NAN, 50}; /* NaN counts in n, never passes: 0.5 */
    assert_int_equal(ckp_auc_posecnn(c, 2, 100.0, &v), CKP_OK);
    assert_true(close_to(v, 0.5, 1e-15, 1e-14));
    const double d[] = {100}; /* exactly at the cap counts: 1.0 */
    assert_int_equal(ckp_auc_posecnn(d, 1, 100.0, &v), CKP_OK);
    assert_true(close_to(v, 1.0, 1e-15, 1e-14));
    const double e[] = {150, 200, INFINITY}; /* official: NaN; ours 0 */
    assert_int_equal(ckp_auc_posecnn(e, 3, 100.0, &v), CKP_OK);
    assert_true(v == 0.0);
    /* Unsorted with a tie: sorted d = .02 .02 .04 .09 (m), accuracy .2 .4 .6 .8; the interval
     * (0, .02] takes the precision of the FIRST tied entry (.2), (.02, .04] takes .6:
     * (.02·.2 + .02·.6 + .05·.8 + .01·.8)·10 = 0.64. */
    const double f[] = {40, 20, 20, 90, 10000};
    assert_int_equal(ckp_auc_posecnn(f, 5, 100.0, &v), CKP_OK);
    assert_true(close_to(v, 0.64, 1e-15, 1e-14));
    assert_int_equal(ckp_auc_posecnn(f, 0, 100.0, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_auc_posecnn(f, 5, 0.0, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_auc_posecnn(NULL, 5, 100.0, &v), CKP_E_INVALID_ARG);
}

static void test_pass_rate(void **state)
{
    (void)state;
    const double e[] = {1.0, 5.0, 9.999, 10.0, NAN};
    double v;
    assert_int_equal(ckp_pass_rate(e, 5, 100.0, 0.1, &v), CKP_OK); /* strictly below 10 mm */
    assert_true(close_to(v, 0.6, 1e-15, 0.0));
    assert_int_equal(ckp_pass_rate(e, 5, 100.0, 0.02, &v), CKP_OK);
    assert_true(close_to(v, 0.2, 1e-15, 0.0));
    assert_int_equal(ckp_pass_rate(e, 5, 0.0, 0.1, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_pass_rate(e, 5, 100.0, NAN, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_pass_rate(e, 0, 100.0, 0.1, &v), CKP_E_INVALID_ARG);
}

/* ============================================================================================
 * Argument errors
 * ========================================================================================== */

static void test_metric_errors(void **state)
{
    (void)state;
    double p[6] = {1, 2, 3, 4, 5, 6}, v = 123.0;
    ckp_pose gt = {{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 500}}, bad = gt;
    bad.R[4] = NAN;
    ckp_camera cam = {572.4114, 573.57043, 325.2611, 242.04899, 0.0}, badcam = cam;
    badcam.fx = -1.0;
    assert_int_equal(ckp_add(NULL, &gt, p, 2, &v), CKP_E_INVALID_ARG);
    assert_true(v == 0.0);
    assert_int_equal(ckp_add(&gt, &gt, p, 0, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_add(&gt, &gt, p, -3, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_add(&gt, &gt, NULL, 2, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_add(&gt, &gt, p, 2, NULL), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_add(&bad, &gt, p, 2, &v), CKP_E_NUMERIC);
    assert_int_equal(ckp_adds(&gt, &bad, p, 2, &v), CKP_E_NUMERIC);
    p[4] = INFINITY;
    assert_int_equal(ckp_add(&gt, &gt, p, 2, &v), CKP_E_NUMERIC);
    assert_non_null(strstr(ckp_last_error_message(), "pts_mm"));
    p[4] = 5.0;
    assert_int_equal(ckp_proj_error(&gt, &gt, &badcam, p, 2, &v), CKP_E_INTRINSICS);
    assert_int_equal(ckp_proj_error(&gt, &gt, NULL, p, 2, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_mspd(&gt, &gt, &badcam, p, 2, NULL, 0, &v), CKP_E_INTRINSICS);
    /* A point at depth 0 makes the projection non-finite. */
    ckp_pose flat = {{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, -3}};
    assert_int_equal(ckp_proj_error(&flat, &gt, &cam, p, 2, &v), CKP_E_NUMERIC);
    assert_int_equal(ckp_mssd(&gt, &gt, p, 2, NULL, 2, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_mssd(&gt, &gt, p, 2, &bad, 1, &v), CKP_E_NUMERIC);
    assert_int_equal(ckp_rotation_error_deg(bad.R, gt.R, &v), CKP_E_NUMERIC);
    assert_int_equal(ckp_rotation_error_deg(NULL, gt.R, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_translation_error_mm(bad.t, NULL, &v), CKP_E_INVALID_ARG);
    double tn[3] = {NAN, 0, 0};
    assert_int_equal(ckp_translation_error_mm(tn, gt.t, &v), CKP_E_NUMERIC);
    assert_true(v == 0.0);
#ifdef CKP_TEST_ALLOC_HOOKS
    for (long k = 0; k < 2; ++k) { /* both ADD-S allocations */
        ckp__alloc_count = 0;
        ckp__alloc_fail_after = k;
        v = 1.0;
        ckp_status st = ckp_adds(&gt, &gt, p, 2, &v);
        ckp__alloc_fail_after = -1;
        assert_int_equal(st, CKP_E_NOMEM);
        assert_true(v == 0.0);
    }
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = 0;
    ckp_status st = ckp_auc_posecnn(p, 2, 100.0, &v);
    ckp__alloc_fail_after = -1;
    assert_int_equal(st, CKP_E_NOMEM);
#endif
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_golden),
        cmocka_unit_test(test_adds_grid_exact),
        cmocka_unit_test(test_point_metrics_basics),
        cmocka_unit_test(test_symmetries),
        cmocka_unit_test(test_auc),
        cmocka_unit_test(test_pass_rate),
        cmocka_unit_test(test_metric_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
