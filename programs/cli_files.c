#define _XOPEN_SOURCE 700 /* realpath */
/* cli_files.c — see cli_files.h. */
#include "cli_files.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static int fail(char *err, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, cap, fmt, ap);
    va_end(ap);
    return 0;
}

int cli_read_file(const char *path, size_t max, char **out, size_t *len, char *err, size_t cap)
{
    *out = NULL;
    *len = 0;
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC); /* F1: a FIFO cannot block */
    if (fd < 0) return fail(err, cap, "cannot open '%s': %s", path, strerror(errno));
    struct stat st;
    const char *why = NULL;
    if (fstat(fd, &st) != 0)
        why = strerror(errno);
    else if (!S_ISREG(st.st_mode)) /* F2 */
        why = "not a regular file";
    else if ((unsigned long long)st.st_size > max) /* F3: before anything is allocated */
        why = "larger than the limit";
    char *buf = why ? NULL : (char *)malloc((size_t)st.st_size + 1);
    if (!why && !buf) why = "out of memory";
    size_t got = 0;
    while (buf && got < (size_t)st.st_size) {
        ssize_t r = read(fd, buf + got, (size_t)st.st_size - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) {
            why = r < 0 ? strerror(errno) : "the file shrank while it was read";
            break;
        }
        got += (size_t)r;
    }
    close(fd);
    if (why) {
        free(buf);
        if (!strcmp(why, "larger than the limit"))
            return fail(err, cap, "'%s' is %llu bytes, larger than the limit of %zu bytes", path,
                        (unsigned long long)st.st_size, max);
        return fail(err, cap, "cannot read '%s': %s", path, why);
    }
    buf[got] = '\0';
    *out = buf;
    *len = got;
    return 1;
}

int cli_output_open(cli_output *o, const char *path, char *err, size_t cap)
{
    memset(o, 0, sizeof *o);
    struct stat st, lst;
    const int exists = stat(path, &st) == 0;
    if (exists && !S_ISREG(st.st_mode)) /* F4: never opened, never removed */
        return fail(err, cap, "cannot write '%s': it exists and is not a regular file", path);
    if (!exists && errno != ENOENT)
        return fail(err, cap, "cannot write '%s': %s", path, strerror(errno));
    /* a symbolic link is followed: the file it names is what gets replaced */
    o->target = exists && lstat(path, &lst) == 0 && S_ISLNK(lst.st_mode) ? realpath(path, NULL)
                                                                         : strdup(path);
    const size_t tcap = o->target ? strlen(o->target) + 48 : 0;
    o->tmp = o->target ? (char *)malloc(tcap) : NULL;
    if (!o->tmp) {
        free(o->target);
        o->target = NULL;
        return fail(err, cap, "cannot write '%s': %s", path, strerror(errno ? errno : ENOMEM));
    }
    const char *slash = strrchr(o->target, '/');
    const int dir_len = slash ? (int)(slash - o->target) + 1 : 0;
    int fd = -1;
    for (unsigned k = 0; fd < 0 && k < 100; ++k) { /* F5: a new name beside the target */
        snprintf(o->tmp, tcap, "%.*s.%s.%ld.%u.tmp", dir_len, o->target, o->target + dir_len,
                 (long)getpid(), k);
        fd = open(o->tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd < 0 && errno != EEXIST) break;
    }
    const int e = errno;
    if (fd >= 0 && exists) (void)fchmod(fd, st.st_mode & 07777); /* keep the target's mode */
    if (fd >= 0 && (o->f = fdopen(fd, "wb")) != NULL) return 1;
    if (fd >= 0) close(fd), unlink(o->tmp);
    free(o->tmp), free(o->target);
    memset(o, 0, sizeof *o);
    return fail(err, cap, "cannot write '%s': %s", path, strerror(e));
}

int cli_output_close(cli_output *o, int commit, char *err, size_t cap)
{
    if (!o->f) return 1;
    /* F6: the stream's error flag, fflush, fsync and fclose checked before the rename */
    errno = 0;
    int ok = commit && !ferror(o->f) && fflush(o->f) == 0 && fsync(fileno(o->f)) == 0;
    int e = errno;
    if (fclose(o->f) != 0 && ok) ok = 0, e = errno;
    if (ok && rename(o->tmp, o->target) != 0) ok = 0, e = errno;
    if (!ok) unlink(o->tmp);
    if (!ok && commit)
        fail(err, cap, "cannot write '%s': %s", o->target, e ? strerror(e) : "write error");
    free(o->tmp), free(o->target);
    memset(o, 0, sizeof *o);
    return ok || !commit;
}

int cli_write_file(const char *path, const void *data, size_t n, char *err, size_t cap)
{
    cli_output o;
    if (!cli_output_open(&o, path, err, cap)) return 0;
    if (n && fwrite(data, 1, n, o.f) != n) {
        cli_output_close(&o, 0, err, cap);
        return fail(err, cap, "cannot write '%s': %s", path, strerror(errno));
    }
    return cli_output_close(&o, 1, err, cap);
}

/* ---- F8–F9 --------------------------------------------------------------------------------- */

/* Which file a path names: st_dev/st_ino of the file, or (not there yet) of its directory with
 * the last name. */
typedef struct file_id {
    int known;
    dev_t dev;
    ino_t ino;
    const char *name; /* NULL: the file itself */
} file_id;

static file_id identify(const char *path)
{
    file_id id = {0, 0, 0, NULL};
    struct stat st;
    if (stat(path, &st) == 0) {
        id.known = 1, id.dev = st.st_dev, id.ino = st.st_ino;
        return id;
    }
    const char *slash = strrchr(path, '/');
    char dir[4096];
    if (!slash)
        snprintf(dir, sizeof dir, ".");
    else
        snprintf(dir, sizeof dir, "%.*s", slash == path ? 1 : (int)(slash - path), path);
    if (stat(dir, &st) == 0) {
        id.known = 1, id.dev = st.st_dev, id.ino = st.st_ino;
        id.name = slash ? slash + 1 : path;
    }
    return id;
}

/* The real path of the directory an output lands in (the output's own, when it exists). */
static char *real_location(const char *path)
{
    char *r = realpath(path, NULL);
    if (r) return r;
    const char *slash = strrchr(path, '/');
    char dir[4096];
    snprintf(dir, sizeof dir, "%.*s",
             !slash          ? 1
             : slash == path ? 1
                             : (int)(slash - path),
             !slash ? "." : path);
    return realpath(dir, NULL);
}

int cli_find_alias(const cli_file_arg *a, int n, const char *inside_option, const char *inside_dir,
                   char *err, size_t cap)
{
    for (int i = 0; i < n; ++i) {
        if (!a[i].path || !a[i].is_output) continue;
        const file_id x = identify(a[i].path);
        for (int j = 0; x.known && j < n; ++j) {
            if (j == i || !a[j].path || (a[j].is_output && j < i)) continue;
            const file_id y = identify(a[j].path);
            if (y.known && x.dev == y.dev && x.ino == y.ino && !x.name == !y.name &&
                (!x.name || !strcmp(x.name, y.name))) {
                snprintf(err, cap, "%s '%s' is the same file as %s '%s'", a[i].option, a[i].path,
                         a[j].option, a[j].path);
                return 1;
            }
        }
        if (!inside_dir) continue;
        char *out = real_location(a[i].path), *dir = realpath(inside_dir, NULL);
        const size_t dl = dir ? strlen(dir) : 0;
        const int inside = out && dir && !strncmp(out, dir, dl) &&
                           (out[dl] == '/' || out[dl] == '\0' || (dl == 1 && dir[0] == '/'));
        free(out), free(dir);
        if (inside) {
            snprintf(err, cap, "%s '%s' is inside %s '%s'", a[i].option, a[i].path, inside_option,
                     inside_dir);
            return 1;
        }
    }
    return 0;
}
