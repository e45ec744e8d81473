#include "file_io.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

unsigned char *sf_file_read_all(const char *path, size_t *n, sf_error *err)
{
    *n = 0;
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    struct stat st;
    if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        int e = fd < 0 ? errno : EISDIR;
        if (fd >= 0)
            close(fd);
        sf_fail(err, SF_ERR_IO, "%s: cannot open: %s", path, strerror(e));
        return NULL;
    }
    size_t size = (size_t)st.st_size, got = 0;
    unsigned char *data = malloc(size + 1);
    while (data && got < size) {
        ssize_t k = read(fd, data + got, size - got);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            break;
        got += (size_t)k;
    }
    close(fd);
    if (!data || got != size) {
        free(data);
        sf_fail(err, data ? SF_ERR_IO : SF_ERR_NOMEM, "%s: cannot read", path);
        return NULL;
    }
    data[size] = 0;
    *n = size;
    return data;
}

void sf_sync_parent(const char *path)
{
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash)
        *(slash == dir ? slash + 1 : slash) = 0;
    int fd = open(slash ? dir : ".", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd >= 0) {
        fsync(fd);
        close(fd);
    }
}

sf_code sf_make_dirs(const char *dir, sf_error *err)
{
    char path[4096];
    size_t n = strlen(dir);
    if (n == 0 || n >= sizeof path)
        return sf_fail(err, SF_ERR_INVALID, "data folder name empty or too long");
    memcpy(path, dir, n + 1);
    for (size_t i = 1; i <= n; i++) {
        if (path[i] != '/' && path[i] != '\0')
            continue;
        if (path[i - 1] == '/')
            continue; /* doubled or trailing slash */
        char c = path[i];
        path[i] = '\0';
        struct stat st;
        if (mkdir(path, 0700) == 0) {
            sf_sync_parent(path);
        } else {
            int e = errno; /* EACCES on an existing folder is fine: go on */
            if (e != EEXIST && !(stat(path, &st) == 0 && S_ISDIR(st.st_mode)))
                return sf_fail(err, SF_ERR_IO, "%s: cannot create the folder: %s", path,
                               strerror(e));
        }
        path[i] = c;
    }
    struct stat st;
    if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode))
        return sf_fail(err, SF_ERR_IO, "%s: not a folder", dir);
    return SF_OK;
}

sf_code sf_file_write_atomic(const char *path, const void *data, size_t n, sf_error *err)
{
    char tmp[4096];
    if (snprintf(tmp, sizeof tmp, "%s.tmp", path) >= (int)sizeof tmp)
        return sf_fail(err, SF_ERR_INVALID, "%s: path too long", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0)
        return sf_fail(err, SF_ERR_IO, "%s: cannot create: %s", tmp, strerror(errno));
    const unsigned char *p = data;
    size_t done = 0;
    while (done < n) {
        ssize_t k = write(fd, p + done, n - done);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            break;
        done += (size_t)k;
    }
    int e = done == n ? 0 : errno ? errno : ENOSPC;
    if (!e && fsync(fd) != 0)
        e = errno;
    if (close(fd) != 0 && !e)
        e = errno;
    if (!e && rename(tmp, path) != 0)
        e = errno;
    if (e) {
        unlink(tmp);
        return sf_fail(err, SF_ERR_IO, "%s: cannot write: %s", path, strerror(e));
    }
    sf_sync_parent(path);
    return SF_OK;
}
