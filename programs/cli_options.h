/*
 * cli_options.h — the table-driven option parser of the `checkerpose` tool.
 *
 * Every command declares a cli_command with a table of cli_option descriptors (terminated by
 * {.kind = CLI_END}); the parser (cli_run_command), the command's --help text, the global usage
 * and the man page are all generated from these tables, so they cannot drift apart. A table may
 * include a shared sub-table (CLI_INCLUDE), e.g. the RANSAC options of estimate, solve-pnp and
 * bop-run. Values are stored at `offset` bytes into the command's argument struct (the offsets
 * of an included table add to the CLI_INCLUDE entry's offset); the defaults shown in --help are
 * read from a struct set up by the command's own init function, the same one the run uses.
 *
 * The tables are kept out of clang-format (between clang-format off/on comments) and written
 * densely, several fields to a line, so that each option reads as one entry.
 *
 * Syntax: `--name value`, `--name=value`, `--flag`; `--` ends the options; `-h`/`--help`
 * prints the command's usage on stdout and exits 0. A later occurrence of an option overrides
 * an earlier one, except for a CLI_STRINGS option, whose occurrences are all kept. Errors (unknown option, missing or bad value, missing required option or
 * operand) print one line naming the option and the value as typed, then one hint line
 * `Try 'checkerpose CMD --help'.`, and exit 2.
 *
 * Implemented in checkerpose_cli.c (with the dispatcher, `help` and `help --man`).
 */
#ifndef CKP_CLI_OPTIONS_H
#define CKP_CLI_OPTIONS_H
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

typedef enum cli_kind {
    CLI_END = 0, /* terminates a table */
    CLI_FLAG,    /* no value; stores 1 in an int32_t */
    CLI_INT,     /* int32_t, decimal, from lo to hi inclusive */
    CLI_NUMBER,  /* double, finite, bounded by lo/hi as the CLI_*_LO / CLI_*_HI flags say */
    CLI_STRING,  /* const char * (points into argv); NULL while not given */
    CLI_CHOICE,  /* int32_t: the value of the name given, from `choices` */
    CLI_LIST,    /* cli_list: exactly `count` finite numbers separated by commas */
    CLI_STRINGS, /* cli_strings: every occurrence, in order (at most CLI_STRINGS_MAX) */
    CLI_INCLUDE  /* the options of the table `sub`, stored relative to `offset` */
} cli_kind;

/* flags */
#define CLI_REQUIRED 0x1u /* CLI_STRING / CLI_LIST / CLI_STRINGS: must be given */
#define CLI_GT_LO 0x2u    /* CLI_NUMBER: value > lo */
#define CLI_GE_LO 0x4u    /* CLI_NUMBER: value >= lo */
#define CLI_LT_HI 0x8u    /* CLI_NUMBER: value < hi */
#define CLI_LE_HI 0x10u   /* CLI_NUMBER: value <= hi */
#define CLI_NAME 0x20u    /* CLI_STRING: non-empty and without '/' (a file name component) */

#define CLI_LIST_MAX 9
#define CLI_STRINGS_MAX 64

typedef struct cli_list {
    int32_t given;          /* 1 when the option was given */
    double v[CLI_LIST_MAX]; /* the numbers, in order */
} cli_list;

typedef struct cli_strings {
    int32_t n;                      /* how many times the option was given */
    const char *v[CLI_STRINGS_MAX]; /* the values (pointing into argv), in order */
} cli_strings;

typedef struct cli_choice {
    const char *name; /* NULL terminates */
    int32_t value;
} cli_choice;

typedef struct cli_option {
    const char *name; /* "--ransac-iters" */
    cli_kind kind;
    const char *metavar;          /* the value's name in the usage: "N", "x,y,w,h" */
    const char *help;             /* what the option does (one or more sentences) */
    const char *unit;             /* "px", "mm", ... or NULL */
    const char *def;              /* default as text; NULL: the initial value (no default for
                                     a flag, a list or a NULL string) */
    double lo, hi;                /* limits (CLI_INT always both, inclusive) */
    int32_t count;                /* CLI_LIST: how many numbers (<= CLI_LIST_MAX) */
    unsigned flags;               /* CLI_REQUIRED, CLI_GT_LO, ... */
    const cli_choice *choices;    /* CLI_CHOICE */
    const struct cli_option *sub; /* CLI_INCLUDE */
    size_t offset;                /* where the value goes, in the argument struct */
} cli_option;

typedef struct cli_command {
    const char *name;          /* "estimate" */
    const char *summary;       /* one line for the global usage */
    const char *description;   /* paragraphs (separated by "\n") for `help CMD`; NULL: none */
    const cli_option *options; /* the table */
    const char *operand;       /* the one required positional argument ("M.ckpw"), NULL: none */
    const char *operand_help;
    size_t operand_offset;    /* const char * in the argument struct */
    size_t args_size;         /* sizeof the argument struct */
    void (*init)(void *args); /* defaults (the struct is zeroed first); NULL: all zero */
    int (*run)(void *args);   /* the command; returns the exit status */
} cli_command;

/* Parses argv (the words after the command name) into a fresh argument struct and runs the
 * command: its exit status, 0 after --help, 2 on a usage error. */
int cli_run_command(const cli_command *c, int argc, char **argv);
/* The command's complete usage (synopsis, description, every option with its value, unit,
 * range or values and default). */
void cli_print_help(const cli_command *c, FILE *f);
/* 1 when the option `name` ("--ransac-px") was given on the command line of the command being
 * run (the parser records every option it stores), 0 otherwise: how a run tells a value typed
 * by the user from the default its init function put there. */
int cli_option_given(const char *name);
/* A usage error of command `cmd` found after parsing: prints "checkerpose CMD: " + the message
 * and the hint line on stderr; returns 2. Quote values with cli_quote. */
int cli_usage_error(const char *cmd, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* 's' between single quotes, whole, control characters as \xHH: a heap copy that stays valid
 * until four later calls (enough for one message); never NULL. */
const char *cli_quote(const char *s);

/* The tool's main(): runs argv[1] as one of the commands (help, --help, -h and --version
 * included) and returns the exit status. */
int cli_dispatch(const cli_command *const *commands, size_t n_commands, int argc, char **argv);

/* --weights (required) and --obj-id (-1 while not given: the only object of a single-object file),
 * the model options of predict, bench and estimate. */
typedef struct cli_model_arg {
    const char *weights;
    int32_t obj_id;
} cli_model_arg;

/* The shared option tables. */
extern const cli_option cli_model_options[];  /* cli_model_arg: --weights, --obj-id */
extern const cli_option cli_decode_options[]; /* ckp_decode_params: --cell-centre, --mask-filter */
extern const cli_option
    cli_ransac_options[]; /* ckp_ransac_params: --ransac-px/-iters/-confidence/-refine */
extern const cli_option cli_camera_option[]; /* cli_list: --K fx,fy,cx,cy (required) */

/* The commands. */
extern const cli_command cli_cmd_inspect, cli_cmd_devices, cli_cmd_load, cli_cmd_version,
    cli_cmd_predict, cli_cmd_bench, cli_cmd_warmup, cli_cmd_estimate, cli_cmd_solve_pnp,
    cli_cmd_bop_run;
#endif
