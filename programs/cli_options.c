#define _POSIX_C_SOURCE 200809L
/*
 * cli_options.c — the `checkerpose` tool's option parser and help generator (cli_options.h):
 * each command declares one table of option descriptors; parsing (strict numbers, ranges,
 * choices, required options, one-line errors naming the option and the value as typed) and the
 * --help text and manual page are generated from that same table, so they cannot drift apart.
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"
#include "cli_common.h"

#define HELP_WIDTH 100 /* help text is wrapped before this column */
#define HELP_COL 28    /* where option descriptions start */

static const char *const k_exit_status =
    "Exit status: 0 success; 1 an error reported by the library (its status name and message are "
    "printed on "
    "stderr) or an unusable input or output file; 2 a usage error.";

const char *cli_quote(const char *s)
{
    static char *ring[4]; /* a few live at once (one message); the last ones stay reachable */
    static int next;
    size_t n = 3;
    for (const unsigned char *p = (const unsigned char *)s; *p; ++p)
        n += *p < 0x20 || *p == 0x7f ? 4 : 1;
    char *q = (char *)malloc(n);
    if (!q) return "'(out of memory)'";
    free(ring[next]);
    ring[next] = q;
    next = (next + 1) % 4;
    char *o = q;
    *o++ = '\'';
    for (const unsigned char *p = (const unsigned char *)s; *p; ++p) {
        if (*p < 0x20 || *p == 0x7f)
            o += sprintf(o, "\\x%02x", *p);
        else
            *o++ = (char)*p;
    }
    *o++ = '\'';
    *o = '\0';
    return q;
}

int cli_usage_error(const char *cmd, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "checkerpose %s: ", cmd);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\nTry 'checkerpose %s --help'.\n", cmd);
    return 2;
}

/* Strict decimal integer: optional sign and digits only, the whole string, in [lo, hi]. */
static int parse_int(const char *s, double lo, double hi, int32_t *out)
{
    const char *d = s + (*s == '+' || *s == '-');
    if (!*d || strspn(d, "0123456789") != strlen(d)) return 0;
    errno = 0;
    char *end;
    const long long v = strtoll(s, &end, 10);
    if (errno == ERANGE || *end || (double)v < lo || (double)v > hi) return 0;
    *out = (int32_t)v;
    return 1;
}

/* Strict finite decimal number (no spaces, nan, inf, hexadecimal): all of s[0, len). */
static int parse_number(const char *s, size_t len, double *out)
{
    if (len == 0 || strspn(s, "0123456789+-.eE") < len) return 0;
    char *buf = (char *)malloc(len + 1), *end;
    if (!buf) return 0;
    memcpy(buf, s, len);
    buf[len] = '\0';
    const double v = strtod(buf, &end);
    const int ok = end == buf + len && isfinite(v);
    free(buf);
    if (ok) *out = v;
    return ok;
}

static int number_in_range(const cli_option *o, double v)
{
    return (!(o->flags & CLI_GT_LO) || v > o->lo) && (!(o->flags & CLI_GE_LO) || v >= o->lo) &&
           (!(o->flags & CLI_LT_HI) || v < o->hi) && (!(o->flags & CLI_LE_HI) || v <= o->hi);
}

/* Decodes v for option o into dst (its place in the argument struct); 0 when v is not valid. */
static int store(const cli_option *o, const char *v, char *dst)
{
    switch (o->kind) {
    case CLI_INT:
        return parse_int(v, o->lo, o->hi, (int32_t *)(void *)dst);
    case CLI_NUMBER: {
        double x;
        if (!parse_number(v, strlen(v), &x) || !number_in_range(o, x)) return 0;
        *(double *)(void *)dst = x;
        return 1;
    }
    case CLI_STRING:
        if ((o->flags & CLI_NAME) && (!*v || strchr(v, '/'))) return 0;
        *(const char **)(void *)dst = v;
        return 1;
    case CLI_STRINGS: {
        cli_strings *l = (cli_strings *)(void *)dst;
        if (l->n >= CLI_STRINGS_MAX) return 0;
        l->v[l->n++] = v;
        return 1;
    }
    case CLI_CHOICE:
        for (const cli_choice *c = o->choices; c->name; ++c)
            if (!strcmp(v, c->name)) {
                *(int32_t *)(void *)dst = c->value;
                return 1;
            }
        return 0;
    case CLI_LIST: {
        cli_list l = {1, {0}};
        const char *p = v;
        for (int32_t k = 0; k < o->count; ++k) {
            const size_t len = strcspn(p, ",");
            if (!parse_number(p, len, &l.v[k]) || (k + 1 < o->count) != (p[len] == ',')) return 0;
            p += len + (p[len] == ',');
        }
        *(cli_list *)(void *)dst = l;
        return 1;
    }
    default:
        return 0;
    }
}

/* What a valid value of o is, as a noun phrase ("an integer from 1 to 1000000"). */
static void describe(const cli_option *o, char *b, size_t cap)
{
    char lo[32], hi[32];
    snprintf(lo, sizeof lo, "%.9g", o->lo);
    snprintf(hi, sizeof hi, "%.9g", o->hi);
    b[0] = '\0';
    if (o->kind == CLI_INT) {
        snprintf(b, cap, "an integer from %lld to %lld", (long long)o->lo, (long long)o->hi);
    } else if (o->kind == CLI_NUMBER) {
        const char *l = o->flags & CLI_GT_LO   ? "greater than "
                        : o->flags & CLI_GE_LO ? "at least "
                                               : NULL;
        const char *h = o->flags & CLI_LT_HI   ? "less than "
                        : o->flags & CLI_LE_HI ? "at most "
                                               : NULL;
        if (l && h)
            snprintf(b, cap, "a number %s%s and %s%s", l, lo, h, hi);
        else if (l || h)
            snprintf(b, cap, "a number %s%s", l ? l : h, l ? lo : hi);
        else
            snprintf(b, cap, "a finite number");
    } else if (o->kind == CLI_CHOICE) {
        size_t n = (size_t)snprintf(b, cap, "one of");
        for (const cli_choice *c = o->choices; c->name && n < cap; ++c)
            n += (size_t)snprintf(b + n, cap - n, "%s %s", c == o->choices ? "" : ",", c->name);
    } else if (o->kind == CLI_LIST) {
        snprintf(b, cap, "%d comma-separated finite numbers", (int)o->count);
    } else if (o->kind == CLI_STRING) {
        snprintf(b, cap, o->flags & CLI_NAME ? "a non-empty name without '/'" : "a string");
    } else if (o->kind == CLI_STRINGS) {
        snprintf(b, cap, "repeatable, up to %d times", CLI_STRINGS_MAX);
    }
}

/* Calls f on every option of table t (included tables expanded in place) with its offset. */
typedef int (*visit_fn)(const cli_option *o, size_t offset, void *ctx);
static int each_option(const cli_option *t, size_t base, visit_fn f, void *ctx)
{
    for (; t->kind != CLI_END; ++t) {
        const size_t at = base + t->offset;
        const int r = t->kind == CLI_INCLUDE ? each_option(t->sub, at, f, ctx) : f(t, at, ctx);
        if (r) return r;
    }
    return 0;
}

static const cli_option *find_option(const cli_option *t, const char *name, size_t len, size_t base,
                                     size_t *offset)
{
    for (; t->kind != CLI_END; ++t) {
        if (t->kind == CLI_INCLUDE) {
            const cli_option *s = find_option(t->sub, name, len, base + t->offset, offset);
            if (s) return s;
        } else if (strlen(t->name) == len && !strncmp(t->name, name, len)) {
            *offset = base + t->offset;
            return t;
        }
    }
    return NULL;
}

typedef struct parse_ctx {
    const cli_command *cmd;
    const char *args;
} parse_ctx;

static int given(const cli_option *o, const char *at)
{
    if (o->kind == CLI_STRING) return *(const char *const *)(const void *)at != NULL;
    if (o->kind == CLI_LIST) return ((const cli_list *)(const void *)at)->given;
    if (o->kind == CLI_STRINGS) return ((const cli_strings *)(const void *)at)->n > 0;
    return 1;
}

static int check_required(const cli_option *o, size_t offset, void *ctx)
{
    const parse_ctx *p = (const parse_ctx *)ctx;
    if (!(o->flags & CLI_REQUIRED) || given(o, p->args + offset)) return 0;
    return cli_usage_error(p->cmd->name, "missing required option %s %s", o->name, o->metavar);
}

/* The options given on the command line of the command being run (cli_option_given). */
static const cli_option *g_given[64];
static int g_n_given;

static void record_given(const cli_option *o)
{
    for (int i = 0; i < g_n_given; ++i)
        if (g_given[i] == o) return;
    if (g_n_given < (int)(sizeof g_given / sizeof g_given[0])) g_given[g_n_given++] = o;
}

int cli_option_given(const char *name)
{
    for (int i = 0; i < g_n_given; ++i)
        if (!strcmp(g_given[i]->name, name)) return 1;
    return 0;
}

/* -1: parsed, run the command; otherwise the exit status (0 after --help). */
static int parse(const cli_command *c, int argc, char **argv, char *args)
{
    int operands_only = 0, have_operand = 0;
    for (int i = 0; i < argc; ++i) {
        const char *a = argv[i];
        if (!operands_only && !strcmp(a, "--")) {
            operands_only = 1;
            continue;
        }
        if (!operands_only && (!strcmp(a, "--help") || !strcmp(a, "-h"))) {
            cli_print_help(c, stdout);
            return 0;
        }
        if (operands_only || a[0] != '-' || a[1] == '\0') {
            if (!c->operand || have_operand)
                return cli_usage_error(c->name, "unexpected argument %s", cli_quote(a));
            *(const char **)(void *)(args + c->operand_offset) = a;
            have_operand = 1;
            continue;
        }
        const char *eq = a[1] == '-' ? strchr(a, '=') : NULL;
        size_t off = 0;
        const cli_option *o =
            find_option(c->options, a, eq ? (size_t)(eq - a) : strlen(a), 0, &off);
        if (!o) return cli_usage_error(c->name, "unknown option %s", cli_quote(a));
        if (o->kind == CLI_FLAG) {
            if (eq)
                return cli_usage_error(c->name, "%s takes no value, got %s", o->name, cli_quote(a));
            *(int32_t *)(void *)(args + off) = 1;
            record_given(o);
            continue;
        }
        const char *v = eq ? eq + 1 : i + 1 < argc ? argv[++i] : NULL;
        if (!v) return cli_usage_error(c->name, "%s: missing value %s", o->name, o->metavar);
        if (!store(o, v, args + off)) {
            char what[256];
            describe(o, what, sizeof what);
            return cli_usage_error(c->name, "%s: %s is not %s%s%s%s", o->name, cli_quote(v), what,
                                   o->kind == CLI_LIST ? " (" : "",
                                   o->kind == CLI_LIST ? o->metavar : "",
                                   o->kind == CLI_LIST ? ")" : "");
        }
        record_given(o);
    }
    parse_ctx p = {c, args};
    const int rc = each_option(c->options, 0, check_required, &p);
    if (rc) return rc;
    if (c->operand && !have_operand)
        return cli_usage_error(c->name, "missing argument %s", c->operand);
    return -1;
}

/* A fresh argument struct with the command's defaults (NULL when out of memory). */
static char *new_args(const cli_command *c)
{
    char *args = (char *)calloc(1, c->args_size ? c->args_size : 1);
    if (args && c->init) c->init(args);
    return args;
}

int cli_run_command(const cli_command *c, int argc, char **argv)
{
    char *args = new_args(c);
    if (!args) {
        fprintf(stderr, "checkerpose: out of memory\n");
        return 1;
    }
    g_n_given = 0;
    int rc = parse(c, argc, argv, args);
    if (rc < 0) rc = c->run(args);
    free(args);
    return rc;
}

/* ---- help text ---------------------------------------------------------------------------------
 */

/* Writes text from column *col, wrapping before HELP_WIDTH to column `indent`; "\n" in the text
 * starts a new line there. */
static void wrap(FILE *f, const char *text, int *col, int indent)
{
    for (const char *p = text; *p;) {
        if (*p == '\n') {
            fputc('\n', f);
            *col = 0;
            ++p;
            continue;
        }
        if (*p == ' ') {
            ++p;
            continue;
        }
        const int n = (int)strcspn(p, " \n");
        if (*col < indent) {
            fprintf(f, "%*s", indent - *col, "");
            *col = indent;
        } else if (*col > indent && *col + 1 + n >= HELP_WIDTH) {
            fprintf(f, "\n%*s", indent, "");
            *col = indent;
        } else if (*col > indent) {
            fputc(' ', f);
            ++*col;
        }
        fwrite(p, 1, (size_t)n, f);
        *col += n;
        p += n;
    }
}

typedef struct synopsis_ctx {
    char *b;
    size_t cap, n;
    int optional;
} synopsis_ctx;

static int add_required(const cli_option *o, size_t offset, void *ctx)
{
    (void)offset;
    synopsis_ctx *s = (synopsis_ctx *)ctx;
    if (!(o->flags & CLI_REQUIRED))
        s->optional = 1;
    else if (s->n < s->cap)
        s->n += (size_t)snprintf(s->b + s->n, s->cap - s->n, " %s %s", o->name, o->metavar);
    return 0;
}

/* "checkerpose estimate --weights M.ckpw ... [OPTION]..." */
static void synopsis(const cli_command *c, char *b, size_t cap)
{
    synopsis_ctx s = {b, cap, 0, 0};
    s.n = (size_t)snprintf(b, cap, "checkerpose %s", c->name);
    each_option(c->options, 0, add_required, &s);
    if (s.optional && s.n < cap) s.n += (size_t)snprintf(b + s.n, cap - s.n, " [OPTION]...");
    if (c->operand && s.n < cap) snprintf(b + s.n, cap - s.n, " %s", c->operand);
}

/* The sentence after an option's help: its value, unit, default and whether it is required
 * ("" for a flag). `defaults` is an argument struct set up by the command's init. */
static void value_details(const cli_option *o, const char *at, char *b, size_t cap)
{
    b[0] = '\0';
    if (o->kind == CLI_FLAG) return;
    char what[256], def[64] = "";
    describe(o, what, sizeof what);
    if (o->def) {
        snprintf(def, sizeof def, "%s", o->def);
    } else if (o->kind == CLI_INT) {
        snprintf(def, sizeof def, "%d", (int)*(const int32_t *)(const void *)at);
    } else if (o->kind == CLI_NUMBER) {
        snprintf(def, sizeof def, "%.9g", *(const double *)(const void *)at);
    } else if (o->kind == CLI_CHOICE) {
        for (const cli_choice *c = o->choices; c->name; ++c)
            if (c->value == *(const int32_t *)(const void *)at)
                snprintf(def, sizeof def, "%s", c->name);
    } else if (o->kind == CLI_STRING && *(const char *const *)(const void *)at) {
        snprintf(def, sizeof def, "%s", *(const char *const *)(const void *)at);
    }
    if (o->kind == CLI_STRING && !(o->flags & CLI_NAME))
        what[0] = '\0'; /* any string: nothing to say */
    size_t n = 0;
    if (what[0]) n += (size_t)snprintf(b + n, cap - n, "%s: %s", o->metavar, what);
    if (o->unit && n < cap)
        n += (size_t)snprintf(b + n, cap - n, "%s%s", n ? ", in " : "Unit: ", o->unit);
    if (def[0] && n < cap)
        n += (size_t)snprintf(b + n, cap - n, "%s%s", n ? "; default: " : "Default: ", def);
    if ((o->flags & CLI_REQUIRED) && n < cap)
        n += (size_t)snprintf(b + n, cap - n, "%s", n ? "; required" : "Required");
    if (n && n + 1 < cap) b[n] = '.', b[n + 1] = '\0';
}

typedef struct help_ctx {
    FILE *f;
    const char *defaults;
} help_ctx;

static int help_option(const cli_option *o, size_t offset, void *ctx)
{
    const help_ctx *h = (const help_ctx *)ctx;
    char left[128], details[512];
    const int flag = o->kind == CLI_FLAG;
    snprintf(left, sizeof left, "  %s%s%s", o->name, flag ? "" : " ", flag ? "" : o->metavar);
    int col = (int)strlen(left);
    fputs(left, h->f);
    if (col >= HELP_COL - 1) {
        fputc('\n', h->f);
        col = 0;
    }
    wrap(h->f, o->help, &col, HELP_COL);
    details[0] = '\0';
    if (o->kind != CLI_FLAG) value_details(o, h->defaults + offset, details, sizeof details);
    if (details[0]) {
        fprintf(h->f, "\n");
        col = 0;
        wrap(h->f, details, &col, HELP_COL);
    }
    fputc('\n', h->f);
    return 0;
}

void cli_print_help(const cli_command *c, FILE *f)
{
    char syn[1024];
    synopsis(c, syn, sizeof syn);
    int col = 0;
    fputs("usage:", f);
    col = 6;
    wrap(f, syn, &col, 7);
    fprintf(f, "\n\n");
    col = 0;
    wrap(f, c->description ? c->description : c->summary, &col, 0);
    fprintf(f, "\n");
    if (c->operand) {
        fprintf(f, "\nArgument:\n");
        help_option(&(cli_option){.name = c->operand, .kind = CLI_FLAG, .help = c->operand_help}, 0,
                    &(help_ctx){f, NULL});
    }
    fprintf(f, "\nOptions:\n");
    char *defaults = new_args(c);
    if (defaults) each_option(c->options, 0, help_option, &(help_ctx){f, defaults});
    free(defaults);
    help_option(
        &(cli_option){.name = "-h, --help", .kind = CLI_FLAG, .help = "Print this help and exit."},
        0, &(help_ctx){f, NULL});
    fprintf(f, "\n");
    col = 0;
    wrap(f, k_exit_status, &col, 0);
    fprintf(f, "\n");
}

/* ==== the dispatcher, help and the manual page =================================================
 */

static const cli_command *const *k_commands; /* set by cli_dispatch */
static size_t n_cmds;

static const char *const k_help_summary =
    "this list, or the complete usage of one command (help CMD)";
static const char *const k_syntax =
    "An option takes its value as the next word or after '=' "
    "(--obj-id 5, --obj-id=5); '--' ends the options; "
    "when an option is repeated the last one counts (unless it is repeatable).";

static const cli_command *find_command(const char *name)
{
    for (size_t i = 0; i < n_cmds; ++i)
        if (!strcmp(k_commands[i]->name, name)) return k_commands[i];
    return NULL;
}

static void global_usage(FILE *f)
{
    fprintf(f, "usage: checkerpose COMMAND [OPTION]... [ARGUMENT]\n\n"
               "6-DoF object pose estimation with CheckerPose (C library, OpenCL).\n\nCommands:\n");
    for (size_t i = 0; i < n_cmds; ++i)
        fprintf(f, "  %-11s %s\n", k_commands[i]->name, k_commands[i]->summary);
    fprintf(f, "  %-11s %s\n\n", "help", k_help_summary);
    int col = 0;
    wrap(f, k_syntax, &col, 0);
    fputc('\n', f);
    col = 0;
    wrap(f,
         "Run 'checkerpose help CMD' (or 'checkerpose CMD --help') for the options of a command;\n"
         "'checkerpose help --man' prints a manual page.\n",
         &col, 0);
    wrap(f, k_exit_status, &col, 0);
    fputc('\n', f);
}

/* s for roff: backslashes and minus signs escaped, a line starting with '.' or '\'' guarded, a
 * newline a line break. */
static void roff(FILE *f, const char *s)
{
    for (int bol = 1; *s; ++s) {
        if (bol && (*s == '.' || *s == '\'')) fputs("\\&", f);
        bol = 0;
        if (*s == '\\')
            fputs("\\e", f);
        else if (*s == '-')
            fputs("\\-", f);
        else if (*s == '\n')
            fputs("\n.br\n", f), bol = 1;
        else
            fputc(*s, f);
    }
}

static int man_option(const cli_option *o, size_t offset, void *ctx)
{
    const help_ctx *h = (const help_ctx *)ctx;
    fputs(".TP\n\\fB", h->f);
    roff(h->f, o->name);
    fputs("\\fR", h->f);
    if (o->kind != CLI_FLAG) {
        fputs(" \\fI", h->f);
        roff(h->f, o->metavar);
        fputs("\\fR", h->f);
    }
    fputc('\n', h->f);
    roff(h->f, o->help);
    char details[512] = "";
    if (o->kind != CLI_FLAG) value_details(o, h->defaults + offset, details, sizeof details);
    if (details[0]) fputc(' ', h->f), roff(h->f, details);
    fputc('\n', h->f);
    return 0;
}

static void print_man(FILE *f)
{
    fprintf(f,
            ".TH CHECKERPOSE 1 \"\" \"checkerpose %s\" \"User Commands\"\n.SH NAME\n"
            "checkerpose \\- 6-DoF object pose estimation with CheckerPose (C library, "
            "OpenCL)\n.SH SYNOPSIS\n"
            "\\fBcheckerpose\\fR \\fICOMMAND\\fR [\\fIOPTION\\fR]... [\\fIARGUMENT\\fR]\n.br\n"
            "\\fBcheckerpose help\\fR [\\fICOMMAND\\fR | \\fB\\-\\-man\\fR]\n.SH DESCRIPTION\n",
            ckp_version_string());
    roff(f, k_syntax);
    fputs(" Every command accepts \\fB\\-h\\fR and \\fB\\-\\-help\\fR.\n.SH COMMANDS\n", f);
    for (size_t i = 0; i < n_cmds; ++i) {
        const cli_command *c = k_commands[i];
        char syn[1024];
        synopsis(c, syn, sizeof syn);
        fprintf(f, ".SS %s\n", c->name);
        roff(f, syn);
        fputs("\n.PP\n", f);
        roff(f, c->description ? c->description : c->summary);
        fputc('\n', f);
        if (c->operand)
            man_option(&(cli_option){.name = c->operand, .kind = CLI_FLAG, .help = c->operand_help},
                       0, &(help_ctx){f, NULL});
        char *defaults = new_args(c);
        if (defaults) each_option(c->options, 0, man_option, &(help_ctx){f, defaults});
        free(defaults);
    }
    fputs(".SH \"EXIT STATUS\"\n", f);
    roff(f, k_exit_status);
    fputc('\n', f);
}

static int cmd_help(int argc, char **argv)
{
    const char *a = argc == 1 ? argv[0] : "";
    if (argc == 0 || !strcmp(a, "help") || !strcmp(a, "--help") || !strcmp(a, "-h")) {
        global_usage(stdout);
        return 0;
    }
    if (!strcmp(a, "--man")) {
        print_man(stdout);
        return 0;
    }
    const cli_command *c = argc == 1 ? find_command(argv[0]) : NULL;
    if (c) {
        cli_print_help(c, stdout);
        return 0;
    }
    if (argc == 1)
        fprintf(stderr, "checkerpose help: unknown command %s\n", cli_quote(argv[0]));
    else
        fprintf(stderr, "checkerpose help: takes one command name (or --man), got %d arguments\n",
                argc);
    fprintf(stderr, "Try 'checkerpose help'.\n");
    return 2;
}

int cli_dispatch(const cli_command *const *commands, size_t n_commands, int argc, char **argv)
{
    k_commands = commands;
    n_cmds = n_commands;
    if (argc < 2) {
        global_usage(stderr);
        return 2;
    }
    const char *name = argv[1];
    if (!strcmp(name, "help") || !strcmp(name, "--help") || !strcmp(name, "-h"))
        return cmd_help(argc - 2, argv + 2);
    if (!strcmp(name, "--version")) name = "version";
    const cli_command *c = find_command(name);
    if (!c) {
        fprintf(stderr, "checkerpose: unknown %s %s\n", name[0] == '-' ? "option" : "command",
                cli_quote(name));
        global_usage(stderr);
        return 2;
    }
    return cli_run_command(c, argc - 2, argv + 2);
}
