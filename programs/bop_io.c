#define _POSIX_C_SOURCE 200809L
/*
 * bop_io.c — BOP dataset readers for `checkerpose bop-run` (see bop_io.h).
 */
#include "bop_io.h"

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli_files.h"
#include "json.h"

static int fail(char *err, size_t cap, const char *fmt, ...)
{
    if (err && cap) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, cap, fmt, ap);
        va_end(ap);
    }
    return 0;
}

/* snprintf through a va_list (paths may be long; truncation is checked by the callers' open). */
static void pathf(char *buf, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, cap, fmt, ap);
    va_end(ap);
}

static int as_int(const json_value *v, int32_t lo, int32_t hi, int32_t *out)
{
    if (!v || v->type != JSON_NUMBER || !isfinite(v->number) || v->number != floor(v->number) ||
        v->number < lo || v->number > hi)
        return 0;
    *out = (int32_t)v->number;
    return 1;
}

static int as_num(const json_value *v, double *out)
{
    if (!v || v->type != JSON_NUMBER || !isfinite(v->number)) return 0;
    *out = v->number;
    return 1;
}

/* Field readers for error messages that name the field: each returns NULL when obj[key] is
 * valid (and stores it), else the problem as text that follows the key ("cam_t_m2c" + "[2] is
 * not finite"), in buf (cap bytes). */
static const char *field_numbers(const json_value *obj, const char *key, double *out, size_t n,
                                 char *buf, size_t cap)
{
    const json_value *a = json_get(obj, key);
    if (!a) return " is missing";
    if (a->type != JSON_ARRAY || a->n != n) {
        snprintf(buf, cap, " must be a list of %zu numbers", n);
        return buf;
    }
    for (size_t i = 0; i < n; ++i) {
        if (a->items[i].type != JSON_NUMBER) {
            snprintf(buf, cap, "[%zu] is not a number", i);
            return buf;
        }
        if (!isfinite(a->items[i].number)) {
            snprintf(buf, cap, "[%zu] is not finite", i);
            return buf;
        }
        out[i] = a->items[i].number;
    }
    return NULL;
}

static const char *field_int(const json_value *obj, const char *key, int32_t lo, int32_t hi,
                             int32_t *out, char *buf, size_t cap)
{
    const json_value *v = json_get(obj, key);
    if (!v) return " is missing";
    if (!as_int(v, lo, hi, out)) {
        snprintf(buf, cap, " must be an integer in [%d, %d]", (int)lo, (int)hi);
        return buf;
    }
    return NULL;
}

/* An optional number: *out keeps its default when the key is absent. */
static const char *field_opt_num(const json_value *obj, const char *key, double *out)
{
    const json_value *v = json_get(obj, key);
    if (v && !as_num(v, out)) return " must be a finite number";
    return NULL;
}

const char *bop_rotation_problem(const double R[9], char *buf, size_t cap)
{
    for (int i = 0; i < 9; ++i)
        if (!isfinite(R[i])) {
            snprintf(buf, cap, "entry %d is not finite", i);
            return buf;
        }
    double e2 = 0; /* ||R^T R - I||_F^2 */
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            double d = -(double)(i == j);
            for (int k = 0; k < 3; ++k)
                d += R[3 * k + i] * R[3 * k + j];
            e2 += d * d;
        }
    const double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                       R[2] * (R[3] * R[7] - R[4] * R[6]);
    if (!(sqrt(e2) <= BOP_ROTATION_TOL))
        snprintf(buf, cap, "is not a rotation (||R^T R - I|| = %.3g, at most %g)", sqrt(e2),
                 BOP_ROTATION_TOL);
    else if (!(det > 0))
        snprintf(buf, cap, "is not a rotation (det %.3g: a reflection)", det);
    else
        return NULL;
    return buf;
}

/* "123" -> 123 (digits only, at most 9 of them). */
static int parse_id(const char *s, int32_t *out)
{
    if (!s || !*s || strlen(s) > 9) return 0;
    long v = 0;
    for (const char *p = s; *p; ++p) {
        if (*p < '0' || *p > '9') return 0;
        v = v * 10 + (*p - '0');
    }
    *out = (int32_t)v;
    return 1;
}

/* An object's numeric key and its index in the object; sorted by (id, index), so that among
 * equal ids the first member in the file comes first (json_get's choice). */
typedef struct key_idx {
    int32_t id;
    size_t idx;
} key_idx;

static int cmp_key(const void *a, const void *b)
{
    const key_idx *x = (const key_idx *)a, *y = (const key_idx *)b;
    if (x->id != y->id) return x->id < y->id ? -1 : 1;
    return x->idx < y->idx ? -1 : x->idx > y->idx;
}

/* ============================================================================================ PLY
 */

typedef struct ply_prop {
    char name[64];
    int type; /* size code: index into the type table */
    int is_list;
    int count_type; /* for lists */
} ply_prop;

typedef struct ply_elem {
    char name[64];
    long long count;
    int n_props;
    ply_prop props[64];
} ply_elem;

static const struct {
    const char *name;
    int size;
} ply_types[] = {{"char", 1},  {"int8", 1},    {"uchar", 1},  {"uint8", 1},
                 {"short", 2}, {"int16", 2},   {"ushort", 2}, {"uint16", 2},
                 {"int", 4},   {"int32", 4},   {"uint", 4},   {"uint32", 4},
                 {"float", 4}, {"float32", 4}, {"double", 8}, {"float64", 8}};
#define PLY_NTYPES ((int)(sizeof ply_types / sizeof ply_types[0]))

static int ply_type(const char *s)
{
    for (int i = 0; i < PLY_NTYPES; ++i)
        if (!strcmp(s, ply_types[i].name)) return i;
    return -1;
}

/* Little-endian scalar of table type `t` at p, as a double. */
static double ply_get(const unsigned char *p, int t)
{
    const char *n = ply_types[t].name;
    switch (ply_types[t].size) {
    case 1:
        return (n[0] == 'u') ? (double)p[0] : (double)(signed char)p[0];
    case 2: {
        uint16_t u = (uint16_t)(p[0] | (p[1] << 8));
        return n[0] == 'u' ? (double)u : (double)(int16_t)u;
    }
    case 4: {
        uint32_t u = (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
                     ((uint32_t)p[3] << 24);
        if (n[0] == 'f') {
            float f;
            memcpy(&f, &u, 4);
            return (double)f;
        }
        return n[0] == 'u' ? (double)u : (double)(int32_t)u;
    }
    default: {
        uint64_t u = 0;
        for (int i = 7; i >= 0; --i)
            u = (u << 8) | p[i];
        double d;
        memcpy(&d, &u, 8);
        return d;
    }
    }
}

/* doc/bad-inputs.md F1–F3: every bop_read_* reads its file through cli_read_file (a FIFO cannot
 * block, regular files only, the size checked first) and hands the text to its bop_parse_* twin. */
static char *slurp(const char *path, size_t max, size_t *len, char *err, size_t cap)
{
    char *text;
    return cli_read_file(path, max, &text, len, err, cap) ? text : NULL;
}

/* ASCII token reader over [p, end). */
static int next_token(const unsigned char **p, const unsigned char *end, double *out)
{
    const unsigned char *q = *p;
    while (q < end && (*q == ' ' || *q == '\t' || *q == '\r' || *q == '\n'))
        ++q;
    if (q >= end) return 0;
    char tok[64];
    size_t k = 0;
    while (q < end && !(*q == ' ' || *q == '\t' || *q == '\r' || *q == '\n')) {
        if (k + 1 >= sizeof tok) return 0;
        tok[k++] = (char)*q++;
    }
    tok[k] = 0;
    char *e;
    *out = strtod(tok, &e);
    if (e == tok || *e) return 0;
    *p = q;
    return 1;
}

/* Reads (or skips) one property of one element record at *p and advances *p. *v receives the
 * scalar value (binary lists: 0; ASCII lists: the last entry). Returns 0 when the data ends
 * early or a list count is not an integer in [0, 1e9] (NaN included: an ASCII count may be
 * any token strtod accepts; float/double count types are rejected in the header). */
static int ply_read_prop(const unsigned char **pp, const unsigned char *end, const ply_prop *pr,
                         int binary, double *v)
{
    const unsigned char *p = *pp;
    long long cnt = 1;
    *v = 0;
    if (binary) {
        if (pr->is_list) {
            const int cs = ply_types[pr->count_type].size;
            if (end - p < cs) return 0;
            const double cv = ply_get(p, pr->count_type);
            p += cs;
            if (!(cv >= 0 && cv <= 1e9)) return 0;
            cnt = (long long)cv;
        }
        if ((long long)(end - p) < cnt * ply_types[pr->type].size) return 0;
        if (!pr->is_list) *v = ply_get(p, pr->type);
        p += cnt * ply_types[pr->type].size;
    } else {
        if (pr->is_list) {
            if (!next_token(&p, end, v) || !(*v >= 0 && *v <= 1e9) || *v != floor(*v))
                return 0; /* NaN too */
            cnt = (long long)*v;
        }
        for (long long q = 0; q < cnt; ++q)
            if (!next_token(&p, end, v)) return 0;
    }
    *pp = p;
    return 1;
}

int bop_parse_ply_vertices(const void *data, size_t len, const char *path, double **out_xyz,
                           int32_t *out_n, char *err, size_t cap)
{
    *out_xyz = NULL;
    *out_n = 0;
    if (!data && len) return fail(err, cap, "'%s': no data", path);
    if (len > BOP_PLY_MAX_FILE_BYTES)
        return fail(err, cap, "'%s' is larger than %llu bytes", path,
                    (unsigned long long)BOP_PLY_MAX_FILE_BYTES);
    const unsigned char *buf = data ? (const unsigned char *)data : (const unsigned char *)"";
    int ok = 0, binary = -1, n_el = 0;
    ply_elem *els = (ply_elem *)calloc(16, sizeof(ply_elem));
    double *xyz = NULL;
    const unsigned char *p = buf, *end = buf + len;
    if (!els) {
        fail(err, cap, "out of memory");
        goto done;
    }
    if (len < 4 || memcmp(buf, "ply", 3) != 0 || (buf[3] != '\n' && buf[3] != '\r')) {
        fail(err, cap, "'%s' is not a PLY file (no 'ply' magic line)", path);
        goto done;
    }
    /* header, line by line */
    for (int lines = 0;; ++lines) {
        const unsigned char *nl = memchr(p, '\n', (size_t)(end - p));
        if (!nl || lines > 10000 || nl - buf > 65536) {
            fail(err, cap, "'%s': no end_header within the first 64 KiB", path);
            goto done;
        }
        char line[512];
        size_t ll = (size_t)(nl - p);
        if (ll && p[ll - 1] == '\r') --ll;
        if (ll >= sizeof line) {
            fail(err, cap, "'%s': header line too long", path);
            goto done;
        }
        memcpy(line, p, ll);
        line[ll] = 0;
        p = nl + 1;
        char a[64] = "", b[64] = "", c[64] = "", d[64] = "", e[64] = "";
        int nt = sscanf(line, "%63s %63s %63s %63s %63s", a, b, c, d, e);
        if (nt <= 0 || !strcmp(a, "comment") || !strcmp(a, "obj_info") || !strcmp(a, "ply"))
            continue;
        if (!strcmp(a, "end_header")) break;
        if (!strcmp(a, "format")) {
            if (!strcmp(b, "ascii"))
                binary = 0;
            else if (!strcmp(b, "binary_little_endian"))
                binary = 1;
            else {
                fail(err, cap,
                     "'%s': unsupported PLY format '%s' (ascii and binary_little_endian only)",
                     path, b);
                goto done;
            }
        } else if (!strcmp(a, "element") && nt == 3) {
            char *ep;
            long long cnt = strtoll(c, &ep, 10);
            if (n_el >= 16) {
                fail(err, cap, "'%s': more than 16 elements", path);
                goto done;
            }
            if (*ep || cnt < 0 || cnt > (long long)1 << 40) {
                fail(err, cap,
                     "'%s': bad element line '%s' (the count must be an integer in [0, 2^40])",
                     path, line);
                goto done;
            }
            snprintf(els[n_el].name, sizeof els[n_el].name, "%s", b);
            els[n_el++].count = cnt;
        } else if (!strcmp(a, "property") && n_el > 0) {
            ply_elem *el = &els[n_el - 1];
            if (el->n_props >= 64) {
                fail(err, cap, "'%s': element '%s' has more than 64 properties", path, el->name);
                goto done;
            }
            ply_prop *pr = &el->props[el->n_props];
            if (!strcmp(b, "list") && nt == 5) {
                pr->is_list = 1;
                pr->count_type = ply_type(c);
                pr->type = ply_type(d);
                snprintf(pr->name, sizeof pr->name, "%s", e);
                if (pr->count_type < 0 || pr->type < 0 ||
                    ply_types[pr->count_type].name[0] == 'f' ||
                    ply_types[pr->count_type].name[0] == 'd') {
                    fail(err, cap, "'%s': bad list property '%s'", path, line);
                    goto done;
                }
            } else if (nt == 3) {
                pr->type = ply_type(b);
                snprintf(pr->name, sizeof pr->name, "%s", c);
                if (pr->type < 0) {
                    fail(err, cap, "'%s': unknown property type '%s'", path, b);
                    goto done;
                }
            } else {
                fail(err, cap, "'%s': bad property line '%s'", path, line);
                goto done;
            }
            el->n_props++;
        } else {
            fail(err, cap, "'%s': unexpected header line '%s'", path, line);
            goto done;
        }
    }
    if (binary < 0) {
        fail(err, cap, "'%s': no format line", path);
        goto done;
    }
    int vi = -1;
    for (int i = 0; i < n_el; ++i)
        if (!strcmp(els[i].name, "vertex")) vi = i;
    if (vi < 0) {
        fail(err, cap, "'%s': no vertex element", path);
        goto done;
    }
    int ix = -1, iy = -1, iz = -1;
    for (int k = 0; k < els[vi].n_props; ++k) {
        const ply_prop *pr = &els[vi].props[k];
        if (pr->is_list) continue;
        if (!strcmp(pr->name, "x")) ix = k;
        if (!strcmp(pr->name, "y")) iy = k;
        if (!strcmp(pr->name, "z")) iz = k;
    }
    if (ix < 0 || iy < 0 || iz < 0) {
        fail(err, cap, "'%s': the vertex element has no x, y, z properties", path);
        goto done;
    }
    const long long nv = els[vi].count;
    if (nv < 1 || nv > BOP_PLY_MAX_VERTICES) {
        fail(err, cap, "'%s': %lld vertices (allowed 1..%d)", path, nv, BOP_PLY_MAX_VERTICES);
        goto done;
    }
    const size_t remaining = (size_t)(end - p);
    /* skip the elements before the vertices (an element without properties has no data: its
     * count, up to 2^40, must not become a loop) */
    for (int i = 0; i < vi; ++i) {
        if (els[i].n_props == 0) continue;
        for (long long r = 0; r < els[i].count; ++r) {
            for (int k = 0; k < els[i].n_props; ++k) {
                double v;
                if (!ply_read_prop(&p, end, &els[i].props[k], binary, &v)) goto truncated;
            }
        }
    }
    /* vertex record layout (binary; lists make it variable: a list takes at least its count) */
    int fixed = 1;
    size_t stride = 0, min_stride = 0, off[64] = {0};
    for (int k = 0; k < els[vi].n_props; ++k) {
        const ply_prop *pr = &els[vi].props[k];
        off[k] = stride;
        if (pr->is_list) fixed = 0;
        stride += (size_t)ply_types[pr->type].size;
        min_stride += (size_t)ply_types[pr->is_list ? pr->count_type : pr->type].size;
    }
    if (binary && fixed && (size_t)nv * stride > (size_t)(end - p)) {
        fail(err, cap, "'%s': %lld vertices need %zu bytes but the file holds %zu after the header",
             path, nv, (size_t)nv * stride, (size_t)(end - p));
        goto done;
    }
    if (binary && !fixed && (size_t)nv * min_stride > (size_t)(end - p)) {
        fail(err, cap,
             "'%s': %lld vertices need at least %zu bytes but the file holds %zu after the header",
             path, nv, (size_t)nv * min_stride, (size_t)(end - p));
        goto done;
    }
    if (!binary && (size_t)nv * (size_t)els[vi].n_props * 2 > remaining + 1) {
        fail(err, cap, "'%s': %lld vertices cannot fit in the %zu bytes after the header", path, nv,
             remaining);
        goto done;
    }
    xyz = (double *)malloc((size_t)nv * 3 * sizeof(double));
    if (!xyz) {
        fail(err, cap, "out of memory for %lld vertices", nv);
        goto done;
    }
    for (long long r = 0; r < nv; ++r) {
        if (binary && fixed) {
            const unsigned char *rec = p + (size_t)r * stride;
            xyz[3 * r] = ply_get(rec + off[ix], els[vi].props[ix].type);
            xyz[3 * r + 1] = ply_get(rec + off[iy], els[vi].props[iy].type);
            xyz[3 * r + 2] = ply_get(rec + off[iz], els[vi].props[iz].type);
            continue;
        }
        for (int k = 0; k < els[vi].n_props; ++k) {
            double v = 0;
            if (!ply_read_prop(&p, end, &els[vi].props[k], binary, &v)) goto truncated;
            if (k == ix)
                xyz[3 * r] = v;
            else if (k == iy)
                xyz[3 * r + 1] = v;
            else if (k == iz)
                xyz[3 * r + 2] = v;
        }
    }
    for (long long i = 0; i < 3 * nv; ++i)
        if (!isfinite(xyz[i])) {
            fail(err, cap, "'%s': vertex %lld is not finite", path, i / 3);
            goto done;
        }
    *out_xyz = xyz;
    *out_n = (int32_t)nv;
    xyz = NULL;
    ok = 1;
    goto done;
truncated:
    fail(err, cap, "'%s': truncated or malformed element data", path);
done:
    free(xyz);
    free(els);
    return ok;
}

int bop_read_ply_vertices(const char *path, double **out_xyz, int32_t *out_n, char *err, size_t cap)
{
    *out_xyz = NULL;
    *out_n = 0;
    size_t len = 0;
    char *buf = slurp(path, BOP_PLY_MAX_FILE_BYTES, &len, err, cap);
    const int ok = buf && bop_parse_ply_vertices(buf, len, path, out_xyz, out_n, err, cap);
    free(buf);
    return ok;
}

/* ================================================================================== models_info */

void bop_models_info_free(bop_models_info *mi)
{
    if (!mi) return;
    for (int32_t i = 0; i < mi->n; ++i) {
        free(mi->models[i].sym_discrete);
        free(mi->models[i].sym_axis);
        free(mi->models[i].sym_offset);
    }
    free(mi->models);
    memset(mi, 0, sizeof *mi);
}

const bop_model_info *bop_models_info_find(const bop_models_info *mi, int32_t obj_id)
{
    for (int32_t i = 0; mi && i < mi->n; ++i)
        if (mi->models[i].obj_id == obj_id) return &mi->models[i];
    return NULL;
}

/* (anything at the path counts: a FIFO or a directory there is then refused by name, F2) */
static int file_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0;
}

/* text (len bytes; NULL reads as empty) parsed with no list or object of more than max_elems
 * elements (F12: the caps are checked while parsing, before the tree is built). NULL with
 * "PREFIXNAME: why" in err when it is not such JSON. */
static json_value *parse_capped(const char *text, size_t len, size_t max_elems, const char *prefix,
                                const char *name, char *err, size_t cap)
{
    char jerr[256];
    json_value *root =
        json_parse_limited(text ? text : "", text ? len : 0, max_elems, jerr, sizeof jerr);
    if (!root) fail(err, cap, "%s%s: %s", prefix, name, jerr);
    return root;
}

/* A symmetries_* list of object `key`: at most `max` entries, with `per` zeroed doubles an entry
 * allocated in *a and, when b is not NULL, in *b (the caller's object owns them either way).
 * Returns 0 with the message in err when it is not such a list or memory runs out. */
static int symmetry_list(const json_value *list, const char *name, int max, size_t per, double **a,
                         double **b, const char *path, const char *key, char *err, size_t cap)
{
    if (list->type != JSON_ARRAY || list->n > (size_t)max)
        return fail(err, cap, "%s: object %s: %s must be a list of at most %d entries", path, key,
                    name, max);
    const size_t n = list->n ? list->n * per : 1;
    *a = (double *)calloc(n, sizeof(double));
    if (b) *b = (double *)calloc(n, sizeof(double));
    if (!*a || (b && !*b)) return fail(err, cap, "%s: out of memory", path);
    return 1;
}

/* models_info.json parsed into `out` (names messages by `path`). */
static int models_info_from_json(const json_value *root, const char *path, bop_models_info *out,
                                 char *err, size_t cap)
{
    char wb[64];
    const char *why;
    key_idx *ids = NULL;
    if (root->type != JSON_OBJECT || root->n == 0)
        return fail(err, cap, "%s: expected a non-empty object keyed by obj_id", path);
    if (root->n > BOP_MAX_MODELS)
        return fail(err, cap, "%s: %zu objects (at most %d)", path, root->n, BOP_MAX_MODELS);
    out->models = (bop_model_info *)calloc(root->n, sizeof(bop_model_info));
    ids = (key_idx *)calloc(root->n, sizeof *ids);
    if (!out->models || !ids) goto oom;
    for (size_t i = 0; i < root->n; ++i) {
        bop_model_info *m = &out->models[out->n++];
        const json_value *v = &root->items[i];
        const char *key = root->keys[i];
        if (!parse_id(key, &m->obj_id) || v->type != JSON_OBJECT) {
            fail(err, cap, "%s: bad entry '%s' (keys are object ids, values objects)", path, key);
            goto bad;
        }
        ids[i].id = m->obj_id;
        ids[i].idx = i;
        const json_value *dm = json_get(v, "diameter");
        if (!dm) {
            fail(err, cap, "%s: object %s: diameter is missing", path, key);
            goto bad;
        }
        if (!as_num(dm, &m->diameter_mm) || !(m->diameter_mm > 0)) {
            fail(err, cap, "%s: object %s: diameter must be a positive number", path, key);
            goto bad;
        }
        const json_value *sd = json_get(v, "symmetries_discrete");
        if (sd) {
            if (!symmetry_list(sd, "symmetries_discrete", BOP_MAX_SYM_DISCRETE, 16,
                               &m->sym_discrete, NULL, path, key, err, cap))
                goto bad;
            for (size_t k = 0; k < sd->n; ++k) {
                const json_value *a = &sd->items[k];
                if (a->type != JSON_ARRAY || a->n != 16) {
                    fail(err, cap,
                         "%s: object %s: symmetries_discrete[%zu] must be a list of 16 numbers",
                         path, key, k);
                    goto bad;
                }
                for (size_t q = 0; q < 16; ++q)
                    if (!as_num(&a->items[q], m->sym_discrete + 16 * k + q)) {
                        fail(err, cap,
                             "%s: object %s: symmetries_discrete[%zu][%zu] is not a finite number",
                             path, key, k, q);
                        goto bad;
                    }
            }
            m->n_sym_discrete = (int32_t)sd->n;
        }
        const json_value *sc = json_get(v, "symmetries_continuous");
        if (sc) {
            if (!symmetry_list(sc, "symmetries_continuous", BOP_MAX_SYM_CONTINUOUS, 3, &m->sym_axis,
                               &m->sym_offset, path, key, err, cap))
                goto bad;
            for (size_t k = 0; k < sc->n; ++k) {
                const json_value *e = &sc->items[k];
                double *ax = m->sym_axis + 3 * k;
                if ((why = field_numbers(e, "axis", ax, 3, wb, sizeof wb))) {
                    fail(err, cap, "%s: object %s: symmetries_continuous[%zu].axis%s", path, key, k,
                         why);
                    goto bad;
                }
                if (!(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2] > 0)) {
                    fail(err, cap, "%s: object %s: symmetries_continuous[%zu].axis is zero", path,
                         key, k);
                    goto bad;
                }
                if (json_get(e, "offset") &&
                    (why = field_numbers(e, "offset", m->sym_offset + 3 * k, 3, wb, sizeof wb))) {
                    fail(err, cap, "%s: object %s: symmetries_continuous[%zu].offset%s", path, key,
                         k, why);
                    goto bad;
                }
            }
            m->n_sym_continuous = (int32_t)sc->n;
        }
    }
    qsort(ids, root->n, sizeof *ids, cmp_key);
    for (size_t i = 1; i < root->n; ++i)
        if (ids[i].id == ids[i - 1].id) {
            fail(err, cap, "%s: obj_id %d appears twice (keys '%s' and '%s')", path, (int)ids[i].id,
                 root->keys[ids[i - 1].idx], root->keys[ids[i].idx]);
            goto bad;
        }
    free(ids);
    return 1;
oom:
    fail(err, cap, "%s: out of memory", path);
bad:
    free(ids);
    bop_models_info_free(out);
    return 0;
}

/* The two documents read whole (below, after the detections' parser). */
typedef enum doc_kind { DOC_MODELS_INFO, DOC_DETECTIONS } doc_kind;
static int parse_doc(doc_kind kind, const char *text, size_t len, const char *name, void *out,
                     char *err, size_t cap);
static int read_doc(doc_kind kind, const char *path, void *out, char *err, size_t cap);

int bop_parse_models_info(const char *text, size_t len, const char *name, bop_models_info *out,
                          char *err, size_t cap)
{
    return parse_doc(DOC_MODELS_INFO, text, len, name, out, err, cap);
}

int bop_read_models_info(const char *dataset_dir, bop_models_info *out, char *err, size_t cap)
{
    char path[4096];
    pathf(path, sizeof path, "%s/models_info.json", dataset_dir);
    if (!file_exists(path)) pathf(path, sizeof path, "%s/models/models_info.json", dataset_dir);
    return read_doc(DOC_MODELS_INFO, path, out, err, cap);
}

/* ======================================================================================= scenes */

/* A scene directory: its id and its name (several names can give one id: 1, 000001). */
typedef struct scene_dir {
    int32_t id;
    char name[12];
} scene_dir;

static int cmp_i32(const void *a, const void *b)
{
    int32_t x = *(const int32_t *)a, y = *(const int32_t *)b;
    return x < y ? -1 : x > y;
}

int bop_list_scenes(const char *dataset_dir, const char *split, int32_t **out_ids, int32_t *out_n,
                    char *err, size_t cap)
{
    *out_ids = NULL;
    *out_n = 0;
    char path[4096];
    pathf(path, sizeof path, "%s/%s", dataset_dir, split);
    DIR *d = opendir(path);
    if (!d)
        return fail(err, cap, "cannot open the split directory '%s': %s", path, strerror(errno));
    scene_dir *dirs = NULL;
    int32_t n = 0, capn = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        int32_t id;
        if (!parse_id(e->d_name, &id)) continue;
        char sub[4096];
        struct stat st;
        pathf(sub, sizeof sub, "%s/%s", path, e->d_name);
        if (stat(sub, &st) != 0 || !S_ISDIR(st.st_mode)) continue;
        if (n == capn) {
            capn = capn ? 2 * capn : 16;
            scene_dir *nd = (scene_dir *)realloc(dirs, (size_t)capn * sizeof *dirs);
            if (!nd || capn > 1000000) {
                free(nd ? nd : dirs);
                closedir(d);
                return fail(err, cap, "too many scenes in '%s'", path);
            }
            dirs = nd;
        }
        dirs[n].id = id;
        memcpy(dirs[n].name, e->d_name, strlen(e->d_name) + 1); /* at most 9 digits (parse_id) */
        ++n;
    }
    closedir(d);
    if (n == 0) {
        free(dirs);
        return fail(err, cap, "no scene directories (numeric names) in '%s'", path);
    }
    qsort(dirs, (size_t)n, sizeof *dirs, cmp_i32); /* (id first) */
    int32_t *ids = (int32_t *)malloc((size_t)n * sizeof *ids);
    for (int32_t i = 0; ids && i < n; ++i) {
        if (i > 0 && dirs[i].id == dirs[i - 1].id) { /* doc/bad-inputs.md F10 */
            fail(err, cap, "'%s/%s' and '%s/%s' are the same scene %d", path, dirs[i - 1].name,
                 path, dirs[i].name, (int)dirs[i].id);
            free(ids), free(dirs);
            return 0;
        }
        ids[i] = dirs[i].id;
    }
    free(dirs);
    if (!ids) return fail(err, cap, "out of memory listing '%s'", path);
    *out_ids = ids;
    *out_n = n;
    return 1;
}

void bop_scene_free(bop_scene *s)
{
    if (!s) return;
    free(s->images);
    free(s->inst);
    memset(s, 0, sizeof *s);
}

/* The members of `obj` whose key is an image id written as "%d" writes it (the keys
 * member_by_id matched before: "7", not "07"), sorted for id_lookup. Returns the count, or -1
 * when out of memory. */
static long index_ids(const json_value *obj, key_idx **out)
{
    *out = (key_idx *)calloc(obj->n ? obj->n : 1, sizeof **out);
    if (!*out) return -1;
    long n = 0;
    for (size_t i = 0; i < obj->n; ++i) {
        int32_t id;
        char canon[16];
        if (!parse_id(obj->keys[i], &id)) continue;
        snprintf(canon, sizeof canon, "%d", (int)id);
        if (strcmp(canon, obj->keys[i]) != 0) continue;
        (*out)[n].id = id;
        (*out)[n++].idx = i;
    }
    qsort(*out, (size_t)n, sizeof **out, cmp_key);
    return n;
}

/* The first member with key "<id>" (binary search in an index_ids table), or NULL. */
static const json_value *id_lookup(const json_value *obj, const key_idx *t, long n, int32_t id)
{
    long lo = 0, hi = n;
    while (lo < hi) {
        const long mid = lo + (hi - lo) / 2;
        if (t[mid].id < id)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo < n && t[lo].id == id ? &obj->items[t[lo].idx] : NULL;
}

/* One scene from its three parsed files js[] (scene_camera, scene_gt, scene_gt_info), messages
 * naming path[]. */
static int scene_from_json(json_value *const js[3], const char *const path[3], bop_scene *out,
                           char *err, size_t cap)
{
    char wb[64];
    const char *why;
    key_idx *keys = NULL, *cam_ix = NULL, *info_ix = NULL;
    for (int i = 0; i < 3; ++i)
        if (js[i]->type != JSON_OBJECT)
            return fail(err, cap, "%s: expected an object keyed by image id", path[i]);
    const json_value *cam = js[0], *gt = js[1], *info = js[2];
    if (gt->n > BOP_SCENE_MAX_IMAGES)
        return fail(err, cap, "%s: %zu images (at most %d per scene)", path[1], gt->n,
                    BOP_SCENE_MAX_IMAGES);
    size_t n_inst = 0;
    keys = (key_idx *)calloc(gt->n ? gt->n : 1, sizeof *keys);
    if (!keys) goto oom;
    for (size_t i = 0; i < gt->n; ++i) {
        if (!parse_id(gt->keys[i], &keys[i].id) || gt->items[i].type != JSON_ARRAY) {
            fail(err, cap, "%s: bad entry '%s' (keys are image ids, values lists)", path[1],
                 gt->keys[i]);
            goto bad;
        }
        keys[i].idx = i;
        n_inst += gt->items[i].n;
        if (n_inst > BOP_SCENE_MAX_INSTANCES) {
            fail(err, cap, "%s: more than %d GT instances in the scene", path[1],
                 BOP_SCENE_MAX_INSTANCES);
            goto bad;
        }
    }
    qsort(keys, gt->n, sizeof *keys, cmp_key);
    for (size_t k = 1; k < gt->n; ++k)
        if (keys[k].id == keys[k - 1].id) {
            fail(err, cap, "%s: image %d appears twice (keys '%s' and '%s')", path[1],
                 (int)keys[k].id, gt->keys[keys[k - 1].idx], gt->keys[keys[k].idx]);
            goto bad;
        }
    const long n_cam = index_ids(cam, &cam_ix), n_info = index_ids(info, &info_ix);
    if (n_cam < 0 || n_info < 0) goto oom;
    out->images = (bop_image *)calloc(gt->n ? gt->n : 1, sizeof(bop_image));
    out->inst = (bop_instance *)calloc(n_inst ? n_inst : 1, sizeof(bop_instance));
    if (!out->images || !out->inst) goto oom;
    for (size_t k = 0; k < gt->n; ++k) {
        const int32_t im = keys[k].id;
        const json_value *g = &gt->items[keys[k].idx];
        bop_image *img = &out->images[out->n_images++];
        img->im_id = im;
        img->first = out->n_inst;
        const json_value *c = id_lookup(cam, cam_ix, n_cam, im);
        if (!c) {
            fail(err, cap, "%s: image %d has no entry (%s lists it)", path[0], (int)im, path[1]);
            goto bad;
        }
        if ((why = field_numbers(c, "cam_K", img->K, 9, wb, sizeof wb))) {
            fail(err, cap, "%s: image %d: cam_K%s", path[0], (int)im, why);
            goto bad;
        }
        const json_value *gi = id_lookup(info, info_ix, n_info, im);
        if (!gi || gi->type != JSON_ARRAY || gi->n != g->n) {
            fail(err, cap, "%s: image %d: expected a list of %zu entries (one per GT instance)",
                 path[2], (int)im, g->n);
            goto bad;
        }
        for (size_t j = 0; j < g->n; ++j) {
            bop_instance *in = &out->inst[out->n_inst];
            in->im_id = im;
            in->gt_index = (int32_t)j;
            const json_value *e = &g->items[j], *f = &gi->items[j];
            if (e->type != JSON_OBJECT) {
                fail(err, cap, "%s: image %d, instance %zu: expected an object", path[1], (int)im,
                     j);
                goto bad;
            }
            const char *field = "obj_id";
            if ((why = field_int(e, field, 0, BOP_MAX_ID, &in->obj_id, wb, sizeof wb)) ||
                (why = field_numbers(e, field = "cam_R_m2c", in->R, 9, wb, sizeof wb)) ||
                (why = field_numbers(e, field = "cam_t_m2c", in->t, 3, wb, sizeof wb))) {
                fail(err, cap, "%s: image %d, instance %zu: %s%s", path[1], (int)im, j, field, why);
                goto bad;
            }
            if ((why = bop_rotation_problem(in->R, wb, sizeof wb))) { /* doc/bad-inputs.md F11 */
                fail(err, cap, "%s: image %d, instance %zu: cam_R_m2c %s", path[1], (int)im, j,
                     why);
                goto bad;
            }
            if (f->type != JSON_OBJECT) {
                fail(err, cap, "%s: image %d, instance %zu: expected an object", path[2], (int)im,
                     j);
                goto bad;
            }
            in->visib_fract = 1.0;
            if ((why = field_numbers(f, field = "bbox_obj", in->bbox_obj, 4, wb, sizeof wb)) ||
                (why = field_opt_num(f, field = "visib_fract", &in->visib_fract))) {
                fail(err, cap, "%s: image %d, instance %zu: %s%s", path[2], (int)im, j, field, why);
                goto bad;
            }
            if (!(in->visib_fract >= 0 && in->visib_fract <= 1)) {
                fail(err, cap, "%s: image %d, instance %zu: visib_fract %g is outside [0, 1]",
                     path[2], (int)im, j, in->visib_fract);
                goto bad;
            }
            out->n_inst++;
        }
        img->count = out->n_inst - img->first;
    }
    free(keys);
    free(cam_ix);
    free(info_ix);
    return 1;
oom:
    fail(err, cap, "%s: out of memory", path[1]);
bad:
    free(keys);
    free(cam_ix);
    free(info_ix);
    bop_scene_free(out);
    return 0;
}

static const char *const scene_file[3] = {"scene_camera.json", "scene_gt.json",
                                          "scene_gt_info.json"};

int bop_read_scene(const char *dataset_dir, const char *split, int32_t scene_id, bop_scene *out,
                   char *err, size_t cap)
{
    memset(out, 0, sizeof *out);
    char path[3][4096], *text[3] = {NULL, NULL, NULL};
    size_t len[3] = {0, 0, 0};
    int ok = 1;
    for (int i = 0; i < 3 && ok; ++i) {
        pathf(path[i], sizeof path[i], "%s/%s/%06d/%s", dataset_dir, split, (int)scene_id,
              scene_file[i]);
        ok = (text[i] = slurp(path[i], JSON_MAX_BYTES, &len[i], err, cap)) != NULL;
    }
    const char *const texts[3] = {text[0], text[1], text[2]};
    const char *const names[3] = {path[0], path[1], path[2]};
    ok = ok && bop_parse_scene(texts, len, names, scene_id, out, err, cap);
    for (int i = 0; i < 3; ++i)
        free(text[i]);
    return ok;
}

int bop_parse_scene(const char *const text[3], const size_t len[3], const char *const name[3],
                    int32_t scene_id, bop_scene *out, char *err, size_t cap)
{
    memset(out, 0, sizeof *out);
    json_value *js[3] = {NULL, NULL, NULL};
    int ok = 0;
    const char *const names[3] = {name && name[0] ? name[0] : scene_file[0],
                                  name && name[1] ? name[1] : scene_file[1],
                                  name && name[2] ? name[2] : scene_file[2]};
    for (int i = 0; i < 3; ++i)
        if (!(js[i] =
                  parse_capped(text[i], len[i], BOP_SCENE_MAX_INSTANCES, "", names[i], err, cap)))
            goto done;
    ok = scene_from_json(js, names, out, err, cap);
    if (ok) out->scene_id = scene_id;
done:
    for (int i = 0; i < 3; ++i)
        json_free(js[i]);
    return ok;
}

/* =================================================================================== detections */

void bop_detections_free(bop_detections *d)
{
    if (!d) return;
    free(d->det);
    memset(d, 0, sizeof *d);
}

static int cmp_det(const void *a, const void *b)
{
    const bop_detection *x = (const bop_detection *)a, *y = (const bop_detection *)b;
    if (x->scene_id != y->scene_id) return x->scene_id < y->scene_id ? -1 : 1;
    if (x->im_id != y->im_id) return x->im_id < y->im_id ? -1 : 1;
    if (x->obj_id != y->obj_id) return x->obj_id < y->obj_id ? -1 : 1;
    return x->score > y->score ? -1 : x->score < y->score;
}

/* One detection record; returns NULL or the problem, prefixed with the field's name, in buf. */
static const char *read_det(const json_value *e, const char *bbox_key, const char *obj_key,
                            bop_detection *d, char *buf, size_t cap)
{
    char wb[64];
    const char *why;
    if (e->type != JSON_OBJECT) return "expected an object";
    if ((why = field_int(e, obj_key, 0, BOP_MAX_ID, &d->obj_id, wb, sizeof wb))) {
        snprintf(buf, cap, "%s%s", obj_key, why);
        return buf;
    }
    if ((why = field_numbers(e, bbox_key, d->bbox, 4, wb, sizeof wb))) {
        snprintf(buf, cap, "%s%s", bbox_key, why);
        return buf;
    }
    d->score = 1.0;
    if ((why = field_opt_num(e, "score", &d->score))) {
        snprintf(buf, cap, "score%s", why);
        return buf;
    }
    return NULL;
}

static int detections_from_json(const json_value *root, const char *path, bop_detections *out,
                                char *err, size_t cap)
{
    char wb[96], wb2[64];
    const char *why;
    size_t n = 0;
    if (root->type == JSON_OBJECT) {
        out->format = 1;
        for (size_t i = 0; i < root->n; ++i) {
            if (root->items[i].type != JSON_ARRAY) {
                fail(err, cap, "detections %s: value of '%s' must be a list of detections", path,
                     root->keys[i]);
                goto bad;
            }
            n += root->items[i].n;
            if (n > BOP_MAX_DETECTIONS) break;
        }
    } else if (root->type == JSON_ARRAY) {
        out->format = 2;
        n = root->n;
    } else {
        fail(err, cap,
             "detections %s: top level must be an object (CheckerPose/GDR-Net) or a list (BOP)",
             path);
        goto bad;
    }
    if (n > BOP_MAX_DETECTIONS) {
        fail(err, cap, "detections %s: more than %d detections", path, BOP_MAX_DETECTIONS);
        goto bad;
    }
    out->det = (bop_detection *)calloc(n ? n : 1, sizeof(bop_detection));
    if (!out->det) {
        fail(err, cap, "detections %s: out of memory", path);
        goto bad;
    }
    if (out->format == 1) {
        for (size_t i = 0; i < root->n; ++i) {
            const char *k = root->keys[i], *slash = strchr(k, '/');
            char a[16];
            int32_t sc, im;
            if (!slash || (size_t)(slash - k) >= sizeof a) goto badkey;
            memcpy(a, k, (size_t)(slash - k));
            a[slash - k] = 0;
            if (!parse_id(a, &sc) || !parse_id(slash + 1, &im)) goto badkey;
            for (size_t j = 0; j < root->items[i].n; ++j) {
                bop_detection *d = &out->det[out->n];
                d->scene_id = sc;
                d->im_id = im;
                if ((why = read_det(&root->items[i].items[j], "bbox_est", "obj_id", d, wb,
                                    sizeof wb))) {
                    fail(err, cap, "detections %s: '%s'[%zu]: %s", path, k, j, why);
                    goto bad;
                }
                out->n++;
            }
            continue;
        badkey:
            fail(err, cap, "detections %s: key '%s' is not \"<scene_id>/<im_id>\"", path, k);
            goto bad;
        }
    } else {
        for (size_t i = 0; i < root->n; ++i) {
            bop_detection *d = &out->det[out->n];
            const json_value *e = &root->items[i];
            const char *field = "scene_id";
            if ((why = read_det(e, "bbox", "category_id", d, wb, sizeof wb))) {
                fail(err, cap, "detections %s: entry %zu: %s", path, i, why);
                goto bad;
            }
            if ((why = field_int(e, field, 0, BOP_MAX_ID, &d->scene_id, wb2, sizeof wb2)) ||
                (why =
                     field_int(e, field = "image_id", 0, BOP_MAX_ID, &d->im_id, wb2, sizeof wb2))) {
                fail(err, cap, "detections %s: entry %zu: %s%s", path, i, field, why);
                goto bad;
            }
            out->n++;
        }
    }
    qsort(out->det, (size_t)out->n, sizeof *out->det, cmp_det);
    return 1;
bad:
    bop_detections_free(out);
    return 0;
}

/* models_info.json or a detections file: *out zeroed, the text parsed with its element cap, then
 * converted. */
static int parse_doc(doc_kind kind, const char *text, size_t len, const char *name, void *out,
                     char *err, size_t cap)
{
    const int mi = kind == DOC_MODELS_INFO;
    memset(out, 0, mi ? sizeof(bop_models_info) : sizeof(bop_detections));
    json_value *root = parse_capped(text, len, mi ? BOP_MAX_MODELS : BOP_MAX_DETECTIONS,
                                    mi ? "" : "detections ", name, err, cap);
    if (!root) return 0;
    const int ok = mi ? models_info_from_json(root, name, (bop_models_info *)out, err, cap)
                      : detections_from_json(root, name, (bop_detections *)out, err, cap);
    json_free(root);
    return ok;
}

/* The same from the file at path (at most JSON_MAX_BYTES). */
static int read_doc(doc_kind kind, const char *path, void *out, char *err, size_t cap)
{
    memset(out, 0, kind == DOC_MODELS_INFO ? sizeof(bop_models_info) : sizeof(bop_detections));
    size_t len = 0;
    char *text = slurp(path, JSON_MAX_BYTES, &len, err, cap);
    const int ok = text && parse_doc(kind, text, len, path, out, err, cap);
    free(text);
    return ok;
}

int bop_parse_detections(const char *text, size_t len, const char *name, bop_detections *out,
                         char *err, size_t cap)
{
    return parse_doc(DOC_DETECTIONS, text, len, name, out, err, cap);
}

int bop_read_detections(const char *path, bop_detections *out, char *err, size_t cap)
{
    return read_doc(DOC_DETECTIONS, path, out, err, cap);
}

const bop_detection *bop_best_detection(const bop_detections *d, int32_t scene_id, int32_t im_id,
                                        int32_t obj_id, double min_score)
{
    if (!d || d->n == 0) return NULL;
    /* first entry >= (scene, im, obj) ignoring score */
    int32_t lo = 0, hi = d->n;
    while (lo < hi) {
        int32_t mid = lo + (hi - lo) / 2;
        const bop_detection *m = &d->det[mid];
        int c = m->scene_id != scene_id ? (m->scene_id < scene_id ? -1 : 1)
                : m->im_id != im_id     ? (m->im_id < im_id ? -1 : 1)
                : m->obj_id != obj_id   ? (m->obj_id < obj_id ? -1 : 1)
                                        : 0;
        if (c < 0)
            lo = mid + 1;
        else
            hi = mid;
    }
    for (int32_t i = lo; i < d->n; ++i) {
        const bop_detection *m = &d->det[i];
        if (m->scene_id != scene_id || m->im_id != im_id || m->obj_id != obj_id) break;
        if (m->score >= min_score) return m; /* sorted by descending score */
    }
    return NULL;
}
