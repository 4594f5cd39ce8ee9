/*
 * json.h — a small, strict JSON reader for the command-line tools (BOP scene files,
 * detections, corr.json). Input is untrusted: sizes, nesting depth and element counts are
 * capped, every error has a message with the byte offset, nothing is allocated past the caps.
 */
#ifndef CKP_EXAMPLES_JSON_H
#define CKP_EXAMPLES_JSON_H

#include <stddef.h>

typedef enum json_type {
    JSON_NULL,
    JSON_BOOL,
    JSON_NUMBER,
    JSON_STRING,
    JSON_ARRAY,
    JSON_OBJECT
} json_type;

typedef struct json_value json_value;
struct json_value {
    json_type type;
    union {
        double number;     /* JSON_NUMBER; JSON_BOOL: 0/1 */
        char *string;      /* JSON_STRING (NUL-terminated, UTF-8 as given, escapes decoded) */
        json_value *items; /* JSON_ARRAY / JSON_OBJECT: elements (arrays) or values (objects) */
    };
    size_t n;    /* JSON_ARRAY / JSON_OBJECT: element count */
    char **keys; /* JSON_OBJECT: keys */
};

#define JSON_MAX_DEPTH 64
#define JSON_MAX_BYTES (256u << 20)
#define JSON_MAX_ITEMS (64u << 20) /* elements of one array or object */

/* Parses `text` (len bytes). Returns NULL on error with a message in err (cap bytes). The tree
 * is one block (json_free frees it) of at most 17 bytes per byte of text, allocated once after
 * the text passed a checking pass: peak memory is at most 18 x the text (doc/bad-inputs.md
 * F12). */
json_value *json_parse(const char *text, size_t len, char *err, size_t cap);
/* The same with a cap on the elements of every array and object (at most JSON_MAX_ITEMS),
 * checked while parsing, before anything is allocated ("too many elements"). */
json_value *json_parse_limited(const char *text, size_t len, size_t max_items, char *err,
                               size_t cap);
/* Reads and parses a file (regular files up to JSON_MAX_BYTES). */
json_value *json_parse_file(const char *path, char *err, size_t cap);
/* Frees a tree json_parse* returned (NULL: nothing); never a value inside it. */
void json_free(json_value *v);
/* Object member by key, or NULL. */
const json_value *json_get(const json_value *obj, const char *key);
/* Fills out[0..n) from an array of numbers of exactly n elements; returns 1 on success. */
int json_numbers(const json_value *arr, double *out, size_t n);

#endif
