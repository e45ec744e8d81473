/* syscall(2), for openat2 (glibc has no wrapper for it). */
#define _DEFAULT_SOURCE
/* GET of the browser client's files (web/) at /. A path is decoded once and
 * must stay inside the folder: no "." or ".." segments, no hidden files, no
 * symbolic link as the last component, regular files only. */
#include "static_files.h"

#include <errno.h>
#include <linux/openat2.h>
#include <sys/syscall.h>
#include <fcntl.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "http_request.h"
#include "media_types.h"
#include "server.h"

#define MAX_STATIC_BYTES (64u << 20)

static const char *media_type(const char *path)
{
    static const struct { const char *ext, *type; } types[] = {
        {".html", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"},
        {".mjs", "text/javascript; charset=utf-8"}, {".css", "text/css; charset=utf-8"},
        {".json", SF_MEDIA_JSON}, {".wasm", "application/wasm"}, {".png", "image/png"},
        {".svg", "image/svg+xml"}, {".ico", "image/x-icon"}, {".txt", "text/plain; charset=utf-8"},
        {".md", "text/markdown; charset=utf-8"}, {".map", SF_MEDIA_JSON},
        {".drc", SF_MEDIA_DRACO}, {".glb", SF_MEDIA_GLB}};
    const char *dot = strrchr(path, '.');
    for (size_t i = 0; dot && i < sizeof types / sizeof *types; i++)
        if (strcmp(dot, types[i].ext) == 0)
            return types[i].type;
    return SF_MEDIA_RAW;
}

/* A safe relative path for openat, or 0. */
static int safe_relative(const char *decoded, char *rel, size_t cap)
{
    const char *p = decoded;
    if (*p != '/')
        return 0;
    p++;
    if (!*p)
        p = "index.html";
    if (strlen(p) >= cap)
        return 0;
    for (const char *seg = p; *seg;) {
        const char *end = strchr(seg, '/');
        size_t n = end ? (size_t)(end - seg) : strlen(seg);
        if (n == 0 || seg[0] == '.' || memchr(seg, '\\', n))
            return 0; /* empty, ".", "..", hidden, or a Windows separator */
        seg += n + (end != NULL);
        if (end && !*seg)
            return 0; /* a trailing slash names a folder */
    }
    strcpy(rel, p);
    return 1;
}

/* rel (a safe relative path) under root, never outside it: with openat2's
 * RESOLVE_BENEATH (a symlinked folder that leads out, "/etc" say, fails;
 * one that stays inside is followed), or where the kernel lacks openat2
 * (before 5.6) one component at a time without following any link. The
 * last component is never a link (O_NOFOLLOW). -1 with errno. */
static int open_beneath(int root, const char *rel)
{
    struct open_how how = {.flags = O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK,
                           .resolve = RESOLVE_BENEATH | RESOLVE_NO_MAGICLINKS};
    int fd = (int)syscall(SYS_openat2, root, rel, &how, sizeof how);
    if (fd >= 0 || errno != ENOSYS)
        return fd;
    int dir = root;
    char seg[1024];
    for (const char *p = rel;;) {
        const char *slash = strchr(p, '/');
        if (!slash) {
            fd = openat(dir, p, O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
            break;
        }
        size_t n = (size_t)(slash - p);
        memcpy(seg, p, n);
        seg[n] = 0;
        int next = openat(dir, seg, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
        if (dir != root)
            close(dir);
        if (next < 0)
            return -1;
        dir = next;
        p = slash + 1;
    }
    if (dir != root)
        close(dir);
    return fd;
}

void sf_http_static_file(sf_conn *c, sf_http_request *r)
{
    char decoded[1024], rel[1024];
    if (c->srv->web_fd < 0 ||
        sf_url_decode(r->path, r->path_len, decoded, sizeof decoded, 0) < 0 ||
        !safe_relative(decoded, rel, sizeof rel)) {
        sf_http_respond_error(c, r, 404, "not found", "no such file");
        return;
    }
    int fd = open_beneath(c->srv->web_fd, rel);
    struct stat st;
    if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) ||
        (size_t)st.st_size > MAX_STATIC_BYTES) {
        if (fd >= 0)
            close(fd);
        sf_http_respond_error(c, r, 404, "not found", "no such file");
        return;
    }
    size_t size = (size_t)st.st_size, got = 0;
    char *data = malloc(size ? size : 1);
    while (data && got < size) {
        ssize_t n = read(fd, data + got, size - got);
        if (n <= 0 && !(n < 0 && errno == EINTR))
            break;
        if (n > 0)
            got += (size_t)n;
    }
    close(fd);
    if (!data || got != size)
        sf_http_respond_error(c, r, 500, "cannot read the file", rel);
    else
        sf_http_respond(c, r, 200, media_type(rel), data, size, "Cache-Control: no-cache\r\n");
    free(data);
}
