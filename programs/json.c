#define _POSIX_C_SOURCE 200809L
/* json.c — see json.h. Recursive descent with an explicit depth cap. */
#include "json.h"

#include "cli_files.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Three passes over the text, the same grammar each time (doc/bad-inputs.md F12):
 *   1. check and count: values, object members, container count, decoded string bytes (and the
 *      per-container cap, so an oversized array fails here, before anything is allocated);
 *   2. the element count of every container, in pre-order, into counts[];
 *   3. build the tree in one block: nodes, key pointers, counts and strings, sized by pass 1.
 * Peak memory is the text plus that block. Per byte of text the block holds at most 17 bytes:
 * a value is sizeof(json_value) = 32 bytes and takes at least 2 bytes of text ("0,": 16 x), a
 * container adds a 4-byte count ("[0]," holds two values and a count in 4 bytes: 17 x), a string
 * or key its decoded bytes and a NUL (never more than its text), a key an 8-byte pointer. So the
 * peak is at most 18 x the text (measured: 17.9 x for 4 MB of [[0],[0],...], 17.3 x for 8 MB of
 * 0,0,...; the reader before this one took ~110 x). */
typedef struct parser {
    const char *s;
    size_t n, i;
    char *err;
    size_t cap;
    int failed;
    size_t max_items;                       /* per array / object */
    size_t n_values, n_keys, n_cont, n_str; /* pass 1 totals; passes 2-3 count again */
    uint32_t *counts;                       /* passes 2-3 */
    json_value *nodes;                      /* pass 3: the pools */
    char **keys;
    char *str;
} parser;

static void fail(parser *p, const char *what)
{
    if (!p->failed) snprintf(p->err, p->cap, "JSON error at byte %zu: %s", p->i, what);
    p->failed = 1;
}

static void ws(parser *p)
{
    while (p->i < p->n &&
           (p->s[p->i] == ' ' || p->s[p->i] == '\t' || p->s[p->i] == '\n' || p->s[p->i] == '\r'))
        ++p->i;
}

static void put_utf8(char *o, size_t *k, unsigned cp)
{
    if (cp < 0x80)
        o[(*k)++] = (char)cp;
    else if (cp < 0x800)
        o[(*k)++] = (char)(0xC0 | (cp >> 6)), o[(*k)++] = (char)(0x80 | (cp & 0x3F));
    else
        o[(*k)++] = (char)(0xE0 | (cp >> 12)), o[(*k)++] = (char)(0x80 | ((cp >> 6) & 0x3F)),
        o[(*k)++] = (char)(0x80 | (cp & 0x3F));
}

static const char k_escapes[] = "\"\"\\\\//b\bf\fn\nr\rt\t";

/* A string: decoded into the string pool in pass 3 (returned), only measured before (a non-NULL
 * dummy is returned). NULL on error. */
static char *string(parser *p)
{
    if (p->i >= p->n || p->s[p->i] != '"') return fail(p, "expected a string"), NULL;
    size_t start = ++p->i, end = start;
    while (end < p->n && p->s[end] != '"')
        end += (p->s[end] == '\\') ? 2 : 1;
    if (end >= p->n) return fail(p, "unterminated string"), NULL;
    static char k_measured[1]; /* the non-NULL result of a measuring pass */
    char *o = p->str;          /* NULL while measuring: nothing is written */
    size_t k = 0;
    while (p->i < end) {
        unsigned char c = (unsigned char)p->s[p->i++];
        if (c < 0x20) return fail(p, "control character in string"), NULL;
        if (c != '\\') {
            if (p->str) o[k] = (char)c;
            ++k;
            continue;
        }
        char e = p->s[p->i++];
        if (e != 'u') {
            const char *m = e ? strchr(k_escapes, e) : NULL;
            if (!m || (m - k_escapes) % 2) return fail(p, "bad escape"), NULL;
            if (p->str) o[k] = m[1];
            ++k;
            continue;
        }
        unsigned cp = 0;
        if (p->i + 4 > end) return fail(p, "bad \\u escape"), NULL;
        for (int d = 0; d < 4; ++d) {
            char h = p->s[p->i++];
            cp <<= 4;
            if (h >= '0' && h <= '9')
                cp |= (unsigned)(h - '0');
            else if (h >= 'a' && h <= 'f')
                cp |= (unsigned)(h - 'a' + 10);
            else if (h >= 'A' && h <= 'F')
                cp |= (unsigned)(h - 'A' + 10);
            else
                return fail(p, "bad \\u escape"), NULL;
        }
        char u[3];
        size_t nu = 0;
        put_utf8(u, &nu, cp); /* 6 source bytes produce at most 3 */
        if (p->str) memcpy(o + k, u, nu);
        k += nu;
    }
    p->i = end + 1;
    p->n_str += k + 1;
    if (!o) return k_measured;
    o[k] = '\0';
    p->str += k + 1;
    return o;
}

/* One value into v (pass 3) or only checked and counted (v NULL). */
static int value(parser *p, json_value *v, int depth)
{
    if (depth > JSON_MAX_DEPTH) return fail(p, "nesting too deep"), 0;
    ws(p);
    if (p->i >= p->n) return fail(p, "unexpected end"), 0;
    p->n_values++;
    char c = p->s[p->i];
    if (c == '{' || c == '[') {
        const int obj = c == '{';
        const size_t ci = p->n_cont++;
        size_t k = 0;
        json_value *items = NULL;
        char **keys = NULL;
        if (v) { /* pass 3: this container's elements, contiguous */
            v->type = obj ? JSON_OBJECT : JSON_ARRAY;
            v->n = p->counts[ci];
            items = v->items = p->nodes, p->nodes += v->n;
            if (obj) keys = v->keys = p->keys, p->keys += v->n;
        }
        ++p->i;
        ws(p);
        if (p->i < p->n && p->s[p->i] == (obj ? '}' : ']')) {
            ++p->i;
        } else {
            for (;; ++k) {
                if (k == p->max_items) return fail(p, "too many elements"), 0; /* before growing */
                if (obj) {
                    ws(p);
                    char *key = string(p);
                    if (!key) return 0;
                    if (keys) keys[k] = key;
                    p->n_keys++;
                    ws(p);
                    if (p->i >= p->n || p->s[p->i] != ':') return fail(p, "expected ':'"), 0;
                    ++p->i;
                }
                if (!value(p, items ? &items[k] : NULL, depth + 1)) return 0;
                ws(p);
                if (p->i >= p->n) return fail(p, "unexpected end"), 0;
                if (p->s[p->i] == ',') {
                    ++p->i;
                    continue;
                }
                if (p->s[p->i] == (obj ? '}' : ']')) break;
                return fail(p, obj ? "expected ',' or '}'" : "expected ',' or ']'"), 0;
            }
            ++p->i, ++k;
        }
        if (p->counts && !v) p->counts[ci] = (uint32_t)k; /* pass 2 */
        return 1;
    }
    if (c == '"') {
        char *str = string(p);
        if (v) v->type = JSON_STRING, v->string = str;
        return str != NULL;
    }
    json_value tmp, *t = v ? v : &tmp;
    memset(t, 0, sizeof *t);
    if (p->n - p->i >= 4 && !strncmp(p->s + p->i, "true", 4))
        return t->type = JSON_BOOL, t->number = 1, p->i += 4, 1;
    if (p->n - p->i >= 5 && !strncmp(p->s + p->i, "false", 5))
        return t->type = JSON_BOOL, p->i += 5, 1;
    if (p->n - p->i >= 4 && !strncmp(p->s + p->i, "null", 4))
        return t->type = JSON_NULL, p->i += 4, 1;
    /* number: validate the JSON grammar, then strtod on a bounded copy */
    size_t j = p->i;
    if (j < p->n && p->s[j] == '-') ++j;
    size_t digits = j;
    while (j < p->n && p->s[j] >= '0' && p->s[j] <= '9')
        ++j;
    if (j == digits) return fail(p, "unexpected character"), 0;
    if (j < p->n && p->s[j] == '.') {
        size_t f = ++j;
        while (j < p->n && p->s[j] >= '0' && p->s[j] <= '9')
            ++j;
        if (j == f) return fail(p, "bad number"), 0;
    }
    if (j < p->n && (p->s[j] == 'e' || p->s[j] == 'E')) {
        ++j;
        if (j < p->n && (p->s[j] == '+' || p->s[j] == '-')) ++j;
        size_t e = j;
        while (j < p->n && p->s[j] >= '0' && p->s[j] <= '9')
            ++j;
        if (j == e) return fail(p, "bad number"), 0;
    }
    char buf[64];
    if (j - p->i >= sizeof buf) return fail(p, "number too long"), 0;
    memcpy(buf, p->s + p->i, j - p->i);
    buf[j - p->i] = '\0';
    t->type = JSON_NUMBER;
    t->number = strtod(buf, NULL);
    if (!isfinite(t->number)) return fail(p, "number out of range"), 0;
    p->i = j;
    return 1;
}

/* One pass over the whole text (root into v, or only checked and counted). */
static int pass(parser *p, json_value *v)
{
    p->i = 0, p->n_values = p->n_keys = p->n_cont = p->n_str = 0;
    if (!value(p, v, 0)) return 0;
    ws(p);
    if (p->i != p->n) return fail(p, "trailing characters"), 0;
    return 1;
}

void json_free(json_value *v)
{
    free(v); /* the root is the start of the one block that holds the tree */
}

json_value *json_parse_limited(const char *text, size_t len, size_t max_items, char *err,
                               size_t cap)
{
    parser p;
    memset(&p, 0, sizeof p);
    p.s = text, p.n = len, p.err = err, p.cap = cap;
    p.max_items = max_items < JSON_MAX_ITEMS ? max_items : JSON_MAX_ITEMS;
    if (cap) err[0] = '\0';
    if (len > JSON_MAX_BYTES) {
        snprintf(err, cap, "JSON text of %zu bytes exceeds the %u-byte cap", len, JSON_MAX_BYTES);
        return NULL;
    }
    if (!pass(&p, NULL)) return NULL;
    /* the block: nodes (the root first), key pointers, container counts, strings */
    const size_t nv = p.n_values, nk = p.n_keys, nc = p.n_cont, ns = p.n_str;
    const size_t off_k = nv * sizeof(json_value), off_c = off_k + nk * sizeof(char *),
                 off_s = off_c + nc * sizeof(uint32_t);
    unsigned char *block = (unsigned char *)malloc(off_s + ns);
    if (!block) {
        snprintf(err, cap, "out of memory (%zu bytes for the JSON tree)", off_s + ns);
        return NULL;
    }
    memset(block, 0, off_s);
    json_value *root = (json_value *)(void *)block;
    p.counts = (uint32_t *)(void *)(block + off_c);
    pass(&p, NULL); /* cannot fail: the same text passed */
    p.nodes = root + 1, p.keys = (char **)(void *)(block + off_k), p.str = (char *)block + off_s;
    pass(&p, root);
    return root;
}

json_value *json_parse(const char *text, size_t len, char *err, size_t cap)
{
    return json_parse_limited(text, len, JSON_MAX_ITEMS, err, cap);
}

json_value *json_parse_file(const char *path, char *err, size_t cap)
{
    char *buf; /* doc/bad-inputs.md F1–F3 */
    size_t n;
    if (!cli_read_file(path, JSON_MAX_BYTES, &buf, &n, err, cap)) return NULL;
    json_value *v = json_parse(buf, n, err, cap);
    free(buf);
    return v;
}

const json_value *json_get(const json_value *obj, const char *key)
{
    if (!obj || obj->type != JSON_OBJECT) return NULL;
    for (size_t i = 0; i < obj->n; ++i)
        if (!strcmp(obj->keys[i], key)) return &obj->items[i];
    return NULL;
}

int json_numbers(const json_value *a, double *out, size_t n)
{
    if (!a || a->type != JSON_ARRAY || a->n != n) return 0;
    for (size_t i = 0; i < n; ++i) {
        if (a->items[i].type != JSON_NUMBER) return 0;
        out[i] = a->items[i].number;
    }
    return 1;
}
