/* Whole files and folders in and out: read one into memory, and write one so that a
 * crash or power cut leaves either the old file or the new, never half of
 * one (written beside it, flushed to disk, then renamed over it). */
#ifndef SF_FILE_IO_H
#define SF_FILE_IO_H

#include <stddef.h>

#include "sf_error.h"

/* The file's bytes (malloc'd, one NUL byte past *n), or NULL with err. */
unsigned char *sf_file_read_all(const char *path, size_t *n, sf_error *err);

/* path gets exactly data[0..n), durably (fsync of the file and its
 * folder) and atomically (rename). */
sf_code sf_file_write_atomic(const char *path, const void *data, size_t n, sf_error *err);

/* So that a file or folder made in path's folder survives a crash (fsync
 * of that folder). Best effort: a folder that can't be synced still works. */
void sf_sync_parent(const char *path);

/* mkdir -p, every folder it creates mode 0700 (the XDG rule for data),
 * each made durable. */
sf_code sf_make_dirs(const char *dir, sf_error *err);

#endif
