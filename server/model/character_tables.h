/* A character's FP table and contours as the files a character folder
 * holds (features.tsv, contours.tsv): sf_character_load reads them back. */
#ifndef SF_CHARACTER_TABLES_H
#define SF_CHARACTER_TABLES_H

#include <stdio.h>

#include "character.h"

/* 0, or -1 on a write error. */
int sf_character_write_features(const sf_character *c, FILE *f);
/* The groups with a contour only (none: the header alone). */
int sf_character_write_contours(const sf_character *c, FILE *f);

#endif
