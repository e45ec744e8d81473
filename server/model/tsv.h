/* Line-by-line reader for the tab-separated tables of a character folder,
 * tracking the line number for error messages. */
#ifndef SF_TSV_H
#define SF_TSV_H

#include <stdio.h>

#include "sf_error.h"

#define SF_TSV_MAX_FIELDS 16
#define SF_TSV_MAX_LINE 65536

typedef struct sf_tsv {
    FILE *file;
    const char *path;
    int line;                 /* 1-based number of the current row */
    char *buf;
    size_t cap;
    int n_fields;
    char *fields[SF_TSV_MAX_FIELDS];
} sf_tsv;

sf_code sf_tsv_open(sf_tsv *t, const char *path, sf_error *err);

/* Advance to the next non-blank row. Returns 1 for a row, 0 at the end, or
 * -1 with err set (read error, over-long line, NUL byte, too many fields). */
int sf_tsv_next(sf_tsv *t, sf_error *err);

/* Check that the current row has exactly n fields named as given. */
sf_code sf_tsv_expect_header(sf_tsv *t, const char *const *names, int n,
                             sf_error *err);

void sf_tsv_close(sf_tsv *t);

#endif
