/* Orthographic views. A view is given by its right and up unit vectors in
 * model coordinates; a stroke point (u, v) is the model point u·right +
 * v·up + depth·toward, toward = right × up pointing at the viewer, with the
 * depth unknown. */
#ifndef SF_VIEW_H
#define SF_VIEW_H

#include "sf_error.h"

/* Every coordinate a request gives (stroke points, given, dragged and base
 * FPs, keyframe FPs) lies within this of the origin on each axis, in cm: a
 * face is 20 cm; beyond it is a mistake, and 1e39 made meshes infinite. */
#define SF_MAX_COORD_CM 1000.0

typedef struct sf_view {
    double right[3], up[3], toward[3];
} sf_view;

/* "front" (XY plane, depth z), "left"/"right" (camera on the subject's
 * left/right), "top" (camera above, face toward the bottom of the view). */
sf_code sf_view_named(const char *name, sf_view *view, sf_error *err);

/* From explicit axes: each must be unit length and the two orthogonal
 * (within 1e-4), else SF_ERR_INVALID. */
sf_code sf_view_from_axes(const double right[3], const double up[3],
                          sf_view *view, sf_error *err);

/* Whether two views have the same axes (toward follows from them),
 * compared as numbers: -0 and 0 are the same. */
int sf_view_same(const sf_view *a, const sf_view *b);

/* (u, v) of a model point, and the model point of (u, v) at a depth. */
void sf_view_project(const sf_view *view, const double p[3], double uv[2]);
void sf_view_unproject(const sf_view *view, const double uv[2], double depth,
                       double p[3]);

#endif
