#include "tsv.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

sf_code sf_tsv_open(sf_tsv *t, const char *path, sf_error *err)
{
    memset(t, 0, sizeof *t);
    t->path = path;
    t->file = fopen(path, "r");
    if (!t->file)
        return sf_fail(err, SF_ERR_IO, "%s: cannot open: %s", path,
                       strerror(errno));
    return SF_OK;
}

int sf_tsv_next(sf_tsv *t, sf_error *err)
{
    for (;;) {
        errno = 0;
        ssize_t len = getline(&t->buf, &t->cap, t->file);
        if (len < 0) {
            if (ferror(t->file)) {
                sf_fail(err, SF_ERR_IO, "%s:%d: read error: %s", t->path,
                        t->line + 1, strerror(errno));
                return -1;
            }
            return 0;
        }
        t->line++;
        if (len > SF_TSV_MAX_LINE) {
            sf_fail(err, SF_ERR_FORMAT, "%s:%d: line longer than %d bytes",
                    t->path, t->line, SF_TSV_MAX_LINE);
            return -1;
        }
        if ((ssize_t)strlen(t->buf) != len) {
            sf_fail(err, SF_ERR_FORMAT, "%s:%d: NUL byte in text", t->path,
                    t->line);
            return -1;
        }
        while (len > 0 && (t->buf[len - 1] == '\n' || t->buf[len - 1] == '\r'))
            t->buf[--len] = '\0';
        if (strspn(t->buf, " \t") == (size_t)len)
            continue; /* blank line */
        t->n_fields = 0;
        char *p = t->buf;
        for (;;) {
            if (t->n_fields == SF_TSV_MAX_FIELDS) {
                sf_fail(err, SF_ERR_FORMAT, "%s:%d: more than %d fields",
                        t->path, t->line, SF_TSV_MAX_FIELDS);
                return -1;
            }
            t->fields[t->n_fields++] = p;
            char *tab = strchr(p, '\t');
            if (!tab)
                break;
            *tab = '\0';
            p = tab + 1;
        }
        return 1;
    }
}

sf_code sf_tsv_expect_header(sf_tsv *t, const char *const *names, int n,
                             sf_error *err)
{
    int ok = t->n_fields == n;
    for (int i = 0; ok && i < n; i++)
        ok = strcmp(t->fields[i], names[i]) == 0;
    if (ok)
        return SF_OK;
    char want[256] = "";
    for (int i = 0; i < n; i++) {
        strncat(want, names[i], sizeof want - strlen(want) - 2);
        if (i + 1 < n)
            strncat(want, " ", sizeof want - strlen(want) - 1);
    }
    return sf_fail(err, SF_ERR_FORMAT, "%s:%d: header must be the columns: %s",
                   t->path, t->line, want);
}

void sf_tsv_close(sf_tsv *t)
{
    if (t->file)
        fclose(t->file);
    free(t->buf);
    memset(t, 0, sizeof *t);
}
