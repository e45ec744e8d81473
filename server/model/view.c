#include "view.h"

#include <math.h>
#include <string.h>

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

sf_code sf_view_from_axes(const double right[3], const double up[3],
                          sf_view *view, sf_error *err)
{
    for (int j = 0; j < 3; j++)
        if (!isfinite(right[j]) || !isfinite(up[j]))
            return sf_fail(err, SF_ERR_INVALID, "view axes must be finite numbers");
    double rr = dot3(right, right), uu = dot3(up, up), ru = dot3(right, up);
    if (fabs(sqrt(rr) - 1.0) > 1e-4 || fabs(sqrt(uu) - 1.0) > 1e-4)
        return sf_fail(err, SF_ERR_INVALID,
                       "view axes must be unit vectors (|right| = %g, |up| = %g)",
                       sqrt(rr), sqrt(uu));
    if (fabs(ru) > 1e-4)
        return sf_fail(err, SF_ERR_INVALID,
                       "view axes must be orthogonal (right·up = %g)", ru);
    memcpy(view->right, right, sizeof view->right);
    memcpy(view->up, up, sizeof view->up);
    view->toward[0] = right[1] * up[2] - right[2] * up[1];
    view->toward[1] = right[2] * up[0] - right[0] * up[2];
    view->toward[2] = right[0] * up[1] - right[1] * up[0];
    return SF_OK;
}

sf_code sf_view_named(const char *name, sf_view *view, sf_error *err)
{
    static const struct {
        const char *name;
        double right[3], up[3];
    } views[] = {
        {"front", {1, 0, 0}, {0, 1, 0}},
        {"left", {0, 0, -1}, {0, 1, 0}},  /* camera at +x, the subject's left */
        {"right", {0, 0, 1}, {0, 1, 0}},  /* camera at -x */
        {"top", {1, 0, 0}, {0, 0, -1}},   /* camera at +y looking down */
    };
    for (size_t i = 0; i < sizeof views / sizeof *views; i++)
        if (strcmp(name, views[i].name) == 0)
            return sf_view_from_axes(views[i].right, views[i].up, view, err);
    return sf_fail(err, SF_ERR_INVALID,
                   "unknown view '%s' (front, left, right, top, or explicit axes)",
                   name);
}

int sf_view_same(const sf_view *a, const sf_view *b)
{
    for (int j = 0; j < 3; j++)
        if (a->right[j] != b->right[j] || a->up[j] != b->up[j])
            return 0;
    return 1;
}

void sf_view_project(const sf_view *view, const double p[3], double uv[2])
{
    uv[0] = dot3(view->right, p);
    uv[1] = dot3(view->up, p);
}

void sf_view_unproject(const sf_view *view, const double uv[2], double depth,
                       double p[3])
{
    for (int j = 0; j < 3; j++)
        p[j] = uv[0] * view->right[j] + uv[1] * view->up[j] + depth * view->toward[j];
}
