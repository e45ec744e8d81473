/* Helpers shared by the unit tests: a tiny synthetic character written to a
 * temporary folder, and file utilities. */
#ifndef SF_TEST_UTIL_H
#define SF_TEST_UTIL_H

#include <stddef.h>

#define TU_GRID 6 /* the synthetic mesh is a TU_GRID × TU_GRID vertex sheet */

/* Write a character with n_poses poses (pose 0 neutral, the rest random
 * blends of 3 deformation modes) to a new temporary folder; returns its path
 * (free it with tu_remove_dir). */
char *tu_make_character(int n_poses, unsigned seed);

/* Replace a file's content. */
void tu_write_file(const char *dir, const char *name, const char *content);

/* Read a whole file into a NUL-terminated buffer (caller frees). */
char *tu_read_file(const char *dir, const char *name, size_t *len);

/* Replace the first occurrence of `from` by `to` in a file. */
void tu_replace_in_file(const char *dir, const char *name, const char *from,
                        const char *to);

void tu_remove_dir(char *dir);

/* Standard normal deviate from a small deterministic generator. */
double tu_gauss(unsigned *state);

#endif
