/*
 * file.c — the library's file access: inputs opened without blocking and accepted only as
 * regular files (doc/bad-inputs.md F1–F3), outputs written to a temporary file in the target's
 * directory and renamed over the target only when every write succeeded (F4–F6).
 */
#define _XOPEN_SOURCE 700 /* realpath */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "ckp_internal.h"

ckp_status ckp__open_input(const char *path, uint64_t max_size, const char *limit_name, int *fd,
                           uint64_t *size)
{
    *fd = -1;
    *size = 0;
    /* F1: O_NONBLOCK so that opening a FIFO cannot block; it is refused right after (F2). */
    int d = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (d < 0) return ckp__fail(CKP_E_IO, "cannot open '%s': %s", path, strerror(errno));
    struct stat sb;
    if (fstat(d, &sb) != 0) {
        int e = errno;
        close(d);
        return ckp__fail(CKP_E_IO, "cannot stat '%s': %s", path, strerror(e));
    }
    if (!S_ISREG(sb.st_mode)) {
        close(d);
        return ckp__fail(CKP_E_IO, "'%s' is not a regular file", path);
    }
    if ((uint64_t)sb.st_size > max_size) { /* F3: before anything is allocated or read */
        close(d);
        return ckp__fail(CKP_E_LIMIT, "'%s' is %lld bytes, over %s", path, (long long)sb.st_size,
                         limit_name);
    }
    *fd = d;
    *size = (uint64_t)sb.st_size;
    return CKP_OK;
}

ckp_status ckp__read_input(const char *path, uint64_t max_size, const char *limit_name,
                           uint8_t **data, size_t *size)
{
    *data = NULL;
    *size = 0;
    int fd;
    uint64_t n64;
    ckp_status s = ckp__open_input(path, max_size, limit_name, &fd, &n64);
    if (s != CKP_OK) return s;
    if (n64 >= SIZE_MAX) {
        close(fd);
        return ckp__fail(CKP_E_LIMIT, "'%s' does not fit in memory", path);
    }
    return ckp__read_fd(fd, n64, path, data, size);
}

ckp_status ckp__read_fd(int fd, uint64_t n64, const char *path, uint8_t **data, size_t *size)
{
    *data = NULL;
    *size = 0;
    const size_t n = (size_t)n64;
    uint8_t *buf = (uint8_t *)ckp__malloc(n ? n : 1);
    if (!buf) {
        close(fd);
        return ckp__fail(CKP_E_NOMEM, "cannot allocate %zu bytes for '%s'", n, path);
    }
    size_t got = 0;
    while (got < n) {
        ssize_t r = read(fd, buf + got, n - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        got += (size_t)r;
    }
    close(fd);
    if (got != n) {
        ckp__free(buf);
        return ckp__fail(CKP_E_IO, "short read on '%s' (%zu of %zu bytes)", path, got, n);
    }
    *data = buf;
    *size = n;
    return CKP_OK;
}

/* F4: the file the output replaces: a symbolic link is followed (the file it names is replaced,
 * as fopen(path, "w") would write through it); anything but a missing path or a regular file
 * is refused, untouched. */
static ckp_status output_target(const char *path, char **target, struct stat *sb, int *exists)
{
    *exists = 0;
    if (stat(path, sb) == 0) {
        if (!S_ISREG(sb->st_mode))
            return ckp__fail(CKP_E_IO, "cannot create '%s': it exists and is not a regular file",
                             path);
        *exists = 1;
    } else if (errno != ENOENT) {
        return ckp__fail(CKP_E_IO, "cannot create '%s': %s", path, strerror(errno));
    }
    struct stat lsb;
    char *t = NULL;
    if (*exists && lstat(path, &lsb) == 0 && S_ISLNK(lsb.st_mode))
        t = realpath(path, NULL);
    else if ((t = (char *)malloc(strlen(path) + 1)) != NULL)
        memcpy(t, path, strlen(path) + 1);
    if (!t) return ckp__fail(CKP_E_IO, "cannot create '%s': %s", path, strerror(errno));
    *target = t;
    return CKP_OK;
}

ckp_status ckp__output_open(const char *path, ckp__output *o)
{
    memset(o, 0, sizeof *o);
    struct stat sb;
    int exists;
    ckp_status s = output_target(path, &o->target, &sb, &exists);
    if (s != CKP_OK) return s;
    const char *slash = strrchr(o->target, '/');
    const size_t dir_len = slash ? (size_t)(slash - o->target) + 1 : 0;
    const size_t cap = strlen(o->target) + 48;
    o->tmp = (char *)malloc(cap);
    if (!o->tmp) {
        free(o->target);
        memset(o, 0, sizeof *o);
        return ckp__fail(CKP_E_NOMEM, "cannot create '%s': out of memory", path);
    }
    /* F5: a new name beside the target (same file system, so rename is atomic), created with
     * O_EXCL so that nothing that exists is ever opened or removed. */
    int fd = -1, e = 0;
    for (unsigned attempt = 0; attempt < 100 && fd < 0; ++attempt) {
        /* pid and the descriptor's address tell concurrent writers (processes, threads) apart */
        snprintf(o->tmp, cap, "%.*s.%s.%ld.%lx.%u.tmp", (int)dir_len, o->target,
                 o->target + dir_len, (long)getpid(), (unsigned long)(uintptr_t)o & 0xffffffu,
                 attempt);
        fd = open(o->tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        e = errno;
        if (fd < 0 && e != EEXIST) break;
    }
    if (fd >= 0 && exists) (void)fchmod(fd, sb.st_mode & 07777); /* keep the target's mode */
    o->f = fd >= 0 ? fdopen(fd, "wb") : NULL;
    if (!o->f) {
        if (fd >= 0) e = errno, close(fd), unlink(o->tmp);
        free(o->tmp), free(o->target);
        memset(o, 0, sizeof *o);
        return ckp__fail(CKP_E_IO, "cannot create '%s': %s", path, strerror(e));
    }
    return CKP_OK;
}

ckp_status ckp__output_close(ckp__output *o, int commit)
{
    if (!o->f) return CKP_OK;
    /* F6: every buffered byte reaches the file (fflush, fsync, fclose all checked) before the
     * rename; on any failure the temporary file is removed and the target is left as it was. */
    int ok = commit && !ferror(o->f) && fflush(o->f) == 0 && fsync(fileno(o->f)) == 0;
    int e = ok ? 0 : errno;
    if (fclose(o->f) != 0 && ok) ok = 0, e = errno;
    if (ok && rename(o->tmp, o->target) != 0) ok = 0, e = errno;
    ckp_status s = CKP_OK;
    if (!ok) {
        unlink(o->tmp);
        if (commit)
            s = ckp__fail(CKP_E_IO, "cannot write '%s': %s", o->target,
                          e ? strerror(e) : "write error");
    }
    free(o->tmp), free(o->target);
    memset(o, 0, sizeof *o);
    return s;
}
