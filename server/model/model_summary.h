/* Human-readable description of a trained model (CLI and logs). */
#ifndef SF_MODEL_SUMMARY_H
#define SF_MODEL_SUMMARY_H

#include <stdio.h>

#include "model.h"

void sf_model_print_summary(const sf_model *m, const char *file, FILE *out);

#endif
