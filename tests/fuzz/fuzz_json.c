/*
 * fuzz_json.c — libFuzzer harness for the strict JSON reader of the command-line tools
 * (programs/json.c): json_parse on arbitrary bytes, then a walk of the whole tree (every
 * string NUL-terminated, counts consistent, json_get / json_numbers on every object/array).
 * On failure the error text must be non-empty and NUL-terminated within the buffer.
 */
#include "json.h"
#include "fuzz_common.h"

static size_t walk(const json_value *v, int depth)
{
    FZ_CHECK(depth <= JSON_MAX_DEPTH + 1, "depth %d beyond the cap", depth);
    size_t count = 1;
    switch (v->type) {
    case JSON_NULL:
    case JSON_BOOL:
    case JSON_NUMBER:
        break;
    case JSON_STRING:
        FZ_CHECK(v->string != NULL, "NULL string");
        (void)strlen(v->string);
        break;
    case JSON_ARRAY: {
        FZ_CHECK(v->n == 0 || v->items, "array without items");
        double tmp[4];
        (void)json_numbers(v, tmp, v->n < 4 ? v->n : 4);
        for (size_t i = 0; i < v->n; ++i)
            count += walk(&v->items[i], depth + 1);
        break;
    }
    case JSON_OBJECT:
        FZ_CHECK(v->n == 0 || (v->items && v->keys), "object without items/keys");
        for (size_t i = 0; i < v->n; ++i) {
            FZ_CHECK(v->keys[i] != NULL, "NULL key");
            FZ_CHECK(json_get(v, v->keys[i]) != NULL, "json_get misses key %zu", i);
            count += walk(&v->items[i], depth + 1);
        }
        (void)json_get(v, "cam_K");
        break;
    default:
        FZ_CHECK(0, "bad type %d", (int)v->type);
    }
    return count;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    /* exact-size copy, so that any read past `size` is an ASan finding */
    char *text = (char *)malloc(size ? size : 1);
    if (size) memcpy(text, data, size);
    char err[160];
    memset(err, 'x', sizeof err);
    json_value *v = json_parse(text, size, err, sizeof err);
    if (v) {
        (void)walk(v, 0);
        json_free(v);
    } else {
        FZ_CHECK(memchr(err, 0, sizeof err) != NULL && err[0] != 0, "error text missing");
    }
    free(text);
    return 0;
}
