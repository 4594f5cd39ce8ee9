/*
 * cli_files.h — how the command-line tool reads and writes files (doc/bad-inputs.md §3.7):
 * every input through cli_read_file (non-blocking open, regular files only, size checked
 * first), every output through cli_output (a temporary file beside the target, renamed over it
 * only when every write succeeded), and the aliasing check run before any work.
 *
 * Failures return 0 with a one-line message naming the file in err (cap bytes).
 */
#ifndef CKP_CLI_FILES_H
#define CKP_CLI_FILES_H

#include <stddef.h>
#include <stdio.h>

/* Reads the whole of `path` (F1–F3): opened O_NONBLOCK (a FIFO cannot block), refused unless a
 * regular file after following symbolic links, refused when larger than max bytes (before any
 * allocation). *out is a malloc block of *len bytes plus a terminating NUL. */
int cli_read_file(const char *path, size_t max, char **out, size_t *len, char *err, size_t cap);

/* An output file (F4–F6). cli_output_open refuses a path that exists and is not a regular file,
 * and creates a new temporary file in its directory (O_EXCL: nothing that exists is opened or
 * removed); write to o->f. cli_output_close(o, 1, ...) checks the stream's error flag, fflush,
 * fsync and fclose, then renames the temporary file over the target (through a symbolic link:
 * the file it names); on any failure, and with commit 0, the temporary file is removed and the
 * target is left as it was. Closing a cli_output that is not open does nothing and succeeds. */
typedef struct cli_output {
    FILE *f;
    char *tmp, *target;
} cli_output;
int cli_output_open(cli_output *o, const char *path, char *err, size_t cap);
int cli_output_close(cli_output *o, int commit, char *err, size_t cap);
/* cli_output_open + one block of bytes + cli_output_close. */
int cli_write_file(const char *path, const void *data, size_t n, char *err, size_t cap);

/* One file named on the command line: its option ("--json"), path (NULL: not given) and role. */
typedef struct cli_file_arg {
    const char *option, *path;
    int is_output;
} cli_file_arg;
/* F8–F9: 1 when an output is the same file as an input or as another output (same st_dev and
 * st_ino after following symbolic links; an output that does not exist yet is identified by its
 * directory's st_dev/st_ino and its name), or, when inside_dir is given, lies inside that
 * directory; err then names both options and paths. 0 when all is well. */
int cli_find_alias(const cli_file_arg *args, int n, const char *inside_option,
                   const char *inside_dir, char *err, size_t cap);

#endif
