/* The model file: one trained character in a single versioned, checksummed
 * binary file, so the server starts without re-training.
 *
 * Layout (all integers and doubles little-endian, whatever the host):
 *   offset 0   8 bytes  magic "SKFMODEL"
 *          8   u32      format version (SF_MODEL_FILE_VERSION)
 *         12   u32      byte-order mark 0x01020304 (reads 0x04030201 if swapped)
 *         16   u64      payload length P
 *         24   P bytes  payload: the fields of sf_model in a fixed order
 *     24 + P   u32      CRC-32 (zlib) of bytes [0, 24 + P)
 * Derived matrices are not stored; they are rebuilt on load. */
#ifndef SF_MODEL_FILE_H
#define SF_MODEL_FILE_H

#include <stddef.h>

#include "model.h"
#include "sf_error.h"

/* 2: the groups' contours (contours.tsv) after the group table.
 * 3: then the texture coordinates (i32 1 and n_vertices × 2 f64, or i32 0).
 * 4: then the rig's weight ranges (i32 1 and n_poses × 2 f64, or i32 0).
 * Version 4 is written; 2 and 3 are still read (no texture coordinates, no
 * ranges). Any other is refused (SF_ERR_CORRUPT, "format version N, this
 * build reads versions 2 to 4 (re-train)"); the server's model cache
 * retrains and rewrites it. */
#define SF_MODEL_FILE_VERSION 4u
#define SF_MODEL_FILE_OLDEST 2u

/* Write atomically (a temporary file renamed over path). *bytes may be NULL. */
sf_code sf_model_save(const sf_model *m, const char *path, size_t *bytes,
                      sf_error *err);

/* Read, verify (size, checksum, version, every count and index) and prepare.
 * A truncated or corrupt file gives SF_ERR_CORRUPT and a message. */
sf_code sf_model_load(const char *path, sf_model *m, sf_error *err);

/* The same on an in-memory image (used by load and by the fuzz tests). */
sf_code sf_model_decode(const unsigned char *data, size_t size, sf_model *m,
                        sf_error *err);
sf_code sf_model_encode(const sf_model *m, unsigned char **data, size_t *size,
                        sf_error *err);

#endif
