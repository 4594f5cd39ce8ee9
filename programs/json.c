#define _POSIX_C_SOURCE 200809L
/* json.c — see json.h. Recursive descent with an explicit depth cap. */
#include "json.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

typedef struct parser {
    const char *s;
    size_t n, i;
    char *err;
    size_t cap;
    int failed;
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

static int value(parser *p, json_value *v, int depth);
static void free_children(json_value *v);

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

static char *string(parser *p)
{
    if (p->i >= p->n || p->s[p->i] != '"') return fail(p, "expected a string"), NULL;
    size_t start = ++p->i, end = start;
    while (end < p->n && p->s[end] != '"')
        end += (p->s[end] == '\\') ? 2 : 1;
    if (end >= p->n) return fail(p, "unterminated string"), NULL;
    char *o = (char *)malloc(end - start + 1); /* decoded text is never longer than the source */
    if (!o) return fail(p, "out of memory"), NULL;
    size_t k = 0;
    while (p->i < end) {
        unsigned char c = (unsigned char)p->s[p->i++];
        if (c < 0x20) return free(o), fail(p, "control character in string"), NULL;
        if (c != '\\') {
            o[k++] = (char)c;
            continue;
        }
        char e = p->s[p->i++];
        switch (e) {
        case '"':
            o[k++] = '"';
            break;
        case '\\':
            o[k++] = '\\';
            break;
        case '/':
            o[k++] = '/';
            break;
        case 'b':
            o[k++] = '\b';
            break;
        case 'f':
            o[k++] = '\f';
            break;
        case 'n':
            o[k++] = '\n';
            break;
        case 'r':
            o[k++] = '\r';
            break;
        case 't':
            o[k++] = '\t';
            break;
        case 'u': {
            unsigned cp = 0;
            if (p->i + 4 > end) return free(o), fail(p, "bad \\u escape"), NULL;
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
                    return free(o), fail(p, "bad \\u escape"), NULL;
            }
            if (cp >= 0x800 && k + 3 > end - start) return free(o), fail(p, "bad \\u escape"), NULL;
            put_utf8(o, &k, cp); /* 6 source bytes produce at most 3 */
            break;
        }
        default:
            return free(o), fail(p, "bad escape"), NULL;
        }
    }
    o[k] = '\0';
    p->i = end + 1;
    return o;
}

static int grow(parser *p, json_value *v, size_t *cap, int with_keys)
{
    if (v->n < *cap) return 1;
    size_t nc = *cap ? *cap * 2 : 8;
    if (nc > (64u << 20)) return fail(p, "too many elements"), 0;
    json_value *ni = (json_value *)realloc(v->items, nc * sizeof *ni);
    if (!ni) return fail(p, "out of memory"), 0;
    v->items = ni;
    if (with_keys) {
        char **nk = (char **)realloc(v->keys, nc * sizeof *nk);
        if (!nk) return fail(p, "out of memory"), 0;
        v->keys = nk;
    }
    *cap = nc;
    return 1;
}

static int value(parser *p, json_value *v, int depth)
{
    memset(v, 0, sizeof *v);
    if (depth > JSON_MAX_DEPTH) return fail(p, "nesting too deep"), 0;
    ws(p);
    if (p->i >= p->n) return fail(p, "unexpected end"), 0;
    char c = p->s[p->i];
    if (c == '{' || c == '[') {
        const int obj = c == '{';
        v->type = obj ? JSON_OBJECT : JSON_ARRAY;
        size_t cap = 0;
        ++p->i;
        ws(p);
        if (p->i < p->n && p->s[p->i] == (obj ? '}' : ']')) return ++p->i, 1;
        for (;;) {
            if (!grow(p, v, &cap, obj)) return 0;
            if (obj) {
                ws(p);
                v->keys[v->n] = string(p);
                if (!v->keys[v->n]) return 0;
                ws(p);
                if (p->i >= p->n || p->s[p->i] != ':')
                    return free(v->keys[v->n]), fail(p, "expected ':'"), 0;
                ++p->i;
            }
            if (!value(p, &v->items[v->n], depth + 1)) {
                free_children(&v->items[v->n]); /* the failed element's finished parts */
                if (obj) free(v->keys[v->n]);
                return 0;
            }
            v->n++;
            ws(p);
            if (p->i >= p->n) return fail(p, "unexpected end"), 0;
            if (p->s[p->i] == ',') {
                ++p->i;
                continue;
            }
            if (p->s[p->i] == (obj ? '}' : ']')) return ++p->i, 1;
            return fail(p, obj ? "expected ',' or '}'" : "expected ',' or ']'"), 0;
        }
    }
    if (c == '"') {
        v->type = JSON_STRING;
        v->string = string(p);
        return v->string != NULL;
    }
    if (p->n - p->i >= 4 && !strncmp(p->s + p->i, "true", 4))
        return v->type = JSON_BOOL, v->number = 1, p->i += 4, 1;
    if (p->n - p->i >= 5 && !strncmp(p->s + p->i, "false", 5))
        return v->type = JSON_BOOL, p->i += 5, 1;
    if (p->n - p->i >= 4 && !strncmp(p->s + p->i, "null", 4))
        return v->type = JSON_NULL, p->i += 4, 1;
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
    v->type = JSON_NUMBER;
    v->number = strtod(buf, NULL);
    if (!isfinite(v->number)) return fail(p, "number out of range"), 0;
    p->i = j;
    return 1;
}

static void free_children(json_value *v)
{
    if (v->type == JSON_STRING) free(v->string);
    if (v->type == JSON_ARRAY || v->type == JSON_OBJECT) {
        for (size_t i = 0; i < v->n; ++i) {
            free_children(&v->items[i]);
            if (v->keys) free(v->keys[i]);
        }
        free(v->items);
        free(v->keys);
    }
}

void json_free(json_value *v)
{
    if (!v) return;
    free_children(v);
    free(v);
}

json_value *json_parse(const char *text, size_t len, char *err, size_t cap)
{
    parser p = {text, len, 0, err, cap, 0};
    if (cap) err[0] = '\0';
    if (len > JSON_MAX_BYTES) {
        snprintf(err, cap, "JSON text of %zu bytes exceeds the %u-byte cap", len, JSON_MAX_BYTES);
        return NULL;
    }
    json_value *v = (json_value *)calloc(1, sizeof *v);
    if (!v) {
        snprintf(err, cap, "out of memory");
        return NULL;
    }
    int ok = value(&p, v, 0);
    if (ok) {
        ws(&p);
        if (p.i != p.n) ok = 0, fail(&p, "trailing characters");
    }
    if (!ok) {
        json_free(v); /* partially built containers: counts cover only finished elements */
        return NULL;
    }
    return v;
}

json_value *json_parse_file(const char *path, char *err, size_t cap)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(err, cap, "cannot open '%s': %s", path, strerror(errno));
        return NULL;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode) ||
        (unsigned long long)st.st_size > JSON_MAX_BYTES) {
        fclose(f);
        snprintf(err, cap, "'%s' is not a regular file of at most %u bytes", path, JSON_MAX_BYTES);
        return NULL;
    }
    size_t n = (size_t)st.st_size;
    char *buf = (char *)malloc(n ? n : 1);
    size_t got = buf ? fread(buf, 1, n, f) : 0;
    fclose(f);
    if (!buf || got != n) {
        free(buf);
        snprintf(err, cap, "cannot read '%s'", path);
        return NULL;
    }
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
