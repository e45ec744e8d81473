/* GET of the browser client's files (web/) at /. A path is decoded once and
 * must stay inside the folder: no "." or ".." segments, no hidden files, no
 * symbolic link as the last component, regular files only. */
#include "static_files.h"

#include <errno.h>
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

void sf_http_static_file(sf_conn *c, sf_http_request *r)
{
    char decoded[1024], rel[1024];
    if (c->srv->web_fd < 0 ||
        sf_url_decode(r->path, r->path_len, decoded, sizeof decoded, 0) < 0 ||
        !safe_relative(decoded, rel, sizeof rel)) {
        sf_http_respond_error(c, r, 404, "not found", "no such file");
        return;
    }
    int fd = openat(c->srv->web_fd, rel, O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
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
