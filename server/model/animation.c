#include "animation.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A frame's worth of slack in the frame count (see animation.h). */
#define FRAME_SLACK 0.001

sf_code sf_keyframes_alloc(sf_keyframes *k, int n, int dim, sf_error *err)
{
    memset(k, 0, sizeof *k);
    if (n < 1 || n > SF_ANIM_MAX_KEYFRAMES)
        return sf_fail(err, SF_ERR_INVALID, "animation: %d keyframes (1 to %d allowed)", n,
                       SF_ANIM_MAX_KEYFRAMES);
    if (dim < 1)
        return sf_fail(err, SF_ERR_INVALID, "animation: keyframes of %d values", dim);
    k->times = calloc((size_t)n, sizeof *k->times);
    k->values = calloc((size_t)n * dim, sizeof *k->values);
    k->labels = calloc((size_t)n, sizeof *k->labels);
    if (!k->times || !k->values || !k->labels) {
        sf_keyframes_free(k);
        return sf_fail(err, SF_ERR_NOMEM, "animation: out of memory for %d keyframes", n);
    }
    k->n = n;
    k->dim = dim;
    return SF_OK;
}

static const char *const interp_names[] = {"spline", "linear", "hold"};
static const char *const ease_names[] = {"none", "in", "out", "in_out"};

const char *sf_interp_name(int i) { return i >= 0 && i < 3 ? interp_names[i] : "spline"; }
const char *sf_ease_name(int e) { return e >= 0 && e < 4 ? ease_names[e] : "none"; }

int sf_interp_parse(const char *name)
{
    for (int i = 0; name && i < 3; i++)
        if (!strcmp(name, interp_names[i]))
            return i;
    return -1;
}

int sf_ease_parse(const char *name)
{
    for (int i = 0; name && i < 4; i++)
        if (!strcmp(name, ease_names[i]))
            return i;
    return -1;
}

void sf_keyframes_free(sf_keyframes *k)
{
    free(k->timing);
    free(k->times);
    free(k->values);
    free(k->labels);
    free(k->meshes);
    free(k->weights);
    memset(k, 0, sizeof *k);
}

typedef struct key_order {
    double t;
    int index;
} key_order;

static int by_time(const void *a, const void *b)
{
    const key_order *x = a, *y = b;
    if (x->t != y->t)
        return x->t < y->t ? -1 : 1;
    return (x->index > y->index) - (x->index < y->index);
}

static sf_code check_tension(double tension, sf_error *err)
{
    if (!(tension >= 0.0 && tension < 1.0))
        return sf_fail(err, SF_ERR_INVALID, "animation: tension %g is outside [0, 1)", tension);
    return SF_OK;
}

sf_code sf_keyframes_sort(sf_keyframes *k, sf_error *err)
{
    if (k->n < 1 || k->n > SF_ANIM_MAX_KEYFRAMES || k->dim < 1 || !k->times || !k->values)
        return sf_fail(err, SF_ERR_INVALID, "animation: %d keyframes (1 to %d allowed)", k->n,
                       SF_ANIM_MAX_KEYFRAMES);
    if (k->meshes)
        return sf_fail(err, SF_ERR_INVALID, "animation: keyframes with meshes come sorted");
    sf_code rc = check_tension(k->tension, err);
    if (rc != SF_OK)
        return rc;
    int n = k->n, dim = k->dim;
    for (int i = 0; i < n; i++) {
        if (!isfinite(k->times[i]))
            return sf_fail(err, SF_ERR_INVALID, "animation: keyframe %d: time is not finite", i);
        for (int j = 0; j < dim; j++)
            if (!isfinite(k->values[(size_t)i * dim + j]))
                return sf_fail(err, SF_ERR_INVALID,
                               "animation: keyframe %d: value %d is not finite", i, j);
    }
    key_order *order = malloc(sizeof *order * n);
    double *values = malloc(sizeof *values * (size_t)n * dim);
    char(*labels)[SF_NAME_LEN] = malloc(sizeof *labels * n);
    sf_key_timing *timing = k->timing ? malloc(sizeof *timing * n) : NULL;
    if (!order || !values || !labels || (k->timing && !timing)) {
        free(order), free(values), free(labels), free(timing);
        return sf_fail(err, SF_ERR_NOMEM, "animation: out of memory");
    }
    for (int i = 0; i < n; i++)
        order[i] = (key_order){k->times[i], i};
    qsort(order, (size_t)n, sizeof *order, by_time);
    for (int i = 1; i < n; i++)
        if (order[i].t == order[i - 1].t) {
            rc = sf_fail(err, SF_ERR_INVALID, "animation: keyframes %d and %d are both at %g s",
                         order[i - 1].index, order[i].index, order[i].t);
            free(order), free(values), free(labels);
            return rc;
        }
    for (int i = 0; i < n; i++) {
        int from = order[i].index;
        k->times[i] = order[i].t;
        memcpy(values + (size_t)i * dim, k->values + (size_t)from * dim, sizeof *values * dim);
        if (timing)
            timing[i] = k->timing[from];
        if (k->labels)
            memcpy(labels[i], k->labels[from], SF_NAME_LEN);
        else
            memset(labels[i], 0, SF_NAME_LEN); /* not a copy of "": that reads past it */
        labels[i][SF_NAME_LEN - 1] = '\0';
    }
    free(order);
    free(k->values);
    free(k->labels);
    k->values = values;
    k->labels = labels;
    if (timing) {
        free(k->timing);
        k->timing = timing;
    }
    return SF_OK;
}

sf_code sf_spline_check(const double *times, int n, double tension, sf_error *err)
{
    if (n < 1 || n > SF_ANIM_MAX_KEYFRAMES || !times)
        return sf_fail(err, SF_ERR_INVALID, "animation: %d keyframes (1 to %d allowed)", n,
                       SF_ANIM_MAX_KEYFRAMES);
    sf_code rc = check_tension(tension, err);
    if (rc != SF_OK)
        return rc;
    for (int i = 0; i < n; i++) {
        if (!isfinite(times[i]))
            return sf_fail(err, SF_ERR_INVALID, "animation: keyframe %d: time is not finite", i);
        if (i > 0 && !(times[i] > times[i - 1]))
            return sf_fail(err, SF_ERR_INVALID,
                           "animation: keyframe times must increase strictly (%g s then %g s)",
                           times[i - 1], times[i]);
    }
    return SF_OK;
}

/* The tangent at keyframe j is a·(p_hi − p_lo): central difference inside,
 * one-sided (the end point duplicated) at the ends. Adds coef·m_j to w. */
static void add_tangent(const double *times, int n, double tension, int j, double coef,
                        double *w)
{
    int lo = j > 0 ? j - 1 : 0, hi = j < n - 1 ? j + 1 : n - 1;
    double a = (1.0 - tension) / (times[hi] - times[lo]);
    w[hi] += coef * a;
    w[lo] -= coef * a;
}

static double ease(int e, double s)
{
    switch (e) {
    case SF_EASE_IN: return s * s;
    case SF_EASE_OUT: return 1.0 - (1.0 - s) * (1.0 - s);
    case SF_EASE_IN_OUT: return s * s * (3.0 - 2.0 * s);
    default: return s;
    }
}

/* sf_spline_weights on checked times, with each segment's timing (NULL: the
 * spline, no easing). */
static void weights(const double *times, const sf_key_timing *timing, int n, double tension,
                    double t, double *w)
{
    memset(w, 0, sizeof *w * n);
    if (n == 1 || t <= times[0]) {
        w[0] = 1.0;
        return;
    }
    if (t >= times[n - 1]) {
        w[n - 1] = 1.0;
        return;
    }
    int lo = 0, hi = n - 1; /* times[lo] <= t < times[hi] */
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (times[mid] <= t)
            lo = mid;
        else
            hi = mid;
    }
    int i = lo;
    double h = times[i + 1] - times[i], s = (t - times[i]) / h;
    sf_key_timing how = timing ? timing[i] : (sf_key_timing){0};
    s = ease(how.ease, s);
    if (how.interp == SF_INTERP_HOLD) {
        w[i] = 1.0;
        return;
    }
    if (how.interp == SF_INTERP_LINEAR) {
        w[i] = 1.0 - s;
        w[i + 1] = s;
        return;
    }
    double s2 = s * s, s3 = s2 * s;
    w[i] += 2 * s3 - 3 * s2 + 1;
    w[i + 1] += -2 * s3 + 3 * s2;
    add_tangent(times, n, tension, i, (s3 - 2 * s2 + s) * h, w);
    add_tangent(times, n, tension, i + 1, (s3 - s2) * h, w);
}

sf_code sf_spline_weights(const double *times, int n, double tension, double t, double *w,
                          sf_error *err)
{
    sf_code rc = sf_spline_check(times, n, tension, err);
    if (rc != SF_OK)
        return rc;
    if (!isfinite(t))
        return sf_fail(err, SF_ERR_INVALID, "animation: sample time is not finite");
    weights(times, NULL, n, tension, t, w);
    return SF_OK;
}

static sf_code check_timing(const sf_key_timing *timing, int n, sf_error *err)
{
    for (int i = 0; timing && i < n; i++)
        if (timing[i].interp > SF_INTERP_HOLD || timing[i].ease > SF_EASE_IN_OUT)
            return sf_fail(err, SF_ERR_INVALID, "animation: keyframe %d: unknown interpolation or easing", i);
    return SF_OK;
}

sf_code sf_timed_weights(const double *times, const sf_key_timing *timing, int n, double tension,
                         double t, double *w, sf_error *err)
{
    sf_code rc = sf_spline_check(times, n, tension, err);
    if (rc == SF_OK)
        rc = check_timing(timing, n, err);
    if (rc != SF_OK)
        return rc;
    if (!isfinite(t))
        return sf_fail(err, SF_ERR_INVALID, "animation: sample time is not finite");
    weights(times, timing, n, tension, t, w);
    return SF_OK;
}

void sf_spline_blend(const double *w, int n, const double *values, int dim, double *out)
{
    memset(out, 0, sizeof *out * dim);
    for (int i = 0; i < n; i++) {
        if (w[i] == 0.0)
            continue;
        const double *p = values + (size_t)i * dim;
        for (int j = 0; j < dim; j++)
            out[j] += w[i] * p[j];
    }
}

sf_code sf_spline_sample(const sf_keyframes *k, double t, double *out, sf_error *err)
{
    double buf[64];
    double *w = k->n <= 64 ? buf : malloc(sizeof *w * (k->n > 0 ? k->n : 1));
    if (!w)
        return sf_fail(err, SF_ERR_NOMEM, "animation: out of memory");
    sf_code rc = sf_spline_weights(k->times, k->n, k->tension, t, w, err);
    if (rc == SF_OK)
        sf_spline_blend(w, k->n, k->values, k->dim, out);
    if (w != buf)
        free(w);
    return rc;
}

sf_code sf_animation_frame_count(double t0, double t1, double fps, int *n_frames,
                                 sf_error *err)
{
    *n_frames = 0;
    if (!(fps > 0.0 && fps <= SF_ANIM_MAX_FPS))
        return sf_fail(err, SF_ERR_INVALID, "animation: %g frames per second (0 to %g allowed)",
                       fps, SF_ANIM_MAX_FPS);
    if (!isfinite(t0) || !isfinite(t1) || t1 < t0)
        return sf_fail(err, SF_ERR_INVALID, "animation: bad time span %g to %g s", t0, t1);
    double span = (t1 - t0) * fps;
    if (!isfinite(span) || span - FRAME_SLACK > SF_ANIM_MAX_FRAMES - 1)
        return sf_fail(err, SF_ERR_INVALID,
                       "animation: %g s at %g fps is over %d frames", t1 - t0, fps,
                       SF_ANIM_MAX_FRAMES);
    if (t1 == t0) {
        *n_frames = 1;
        return SF_OK;
    }
    double last = ceil(span - FRAME_SLACK);
    *n_frames = 1 + (last < 1.0 ? 1 : (int)last);
    return SF_OK;
}

void sf_anim_frames_free(sf_anim_frames *f)
{
    free(f->times);
    free(f->weights);
    memset(f, 0, sizeof *f);
}

sf_code sf_animation_frames(const double *times, int n, double tension, double fps,
                            sf_anim_frames *out, sf_error *err)
{
    return sf_animation_frames_timed(times, NULL, n, tension, fps, out, err);
}

sf_code sf_animation_frames_timed(const double *times, const sf_key_timing *timing, int n,
                                  double tension, double fps, sf_anim_frames *out, sf_error *err)
{
    memset(out, 0, sizeof *out);
    sf_code rc = sf_spline_check(times, n, tension, err);
    if (rc == SF_OK)
        rc = check_timing(timing, n, err);
    int nf;
    if (rc == SF_OK)
        rc = sf_animation_frame_count(times[0], times[n - 1], fps, &nf, err);
    if (rc != SF_OK)
        return rc;
    out->times = malloc(sizeof *out->times * nf);
    out->weights = malloc(sizeof *out->weights * (size_t)nf * n);
    if (!out->times || !out->weights) {
        sf_anim_frames_free(out);
        return sf_fail(err, SF_ERR_NOMEM, "animation: out of memory for %d frames", nf);
    }
    out->n_frames = nf;
    out->n_keys = n;
    out->fps = fps;
    for (int j = 0; j < nf; j++) {
        out->times[j] = j == nf - 1 ? times[n - 1] : times[0] + j / fps;
        weights(times, timing, n, tension, out->times[j], out->weights + (size_t)j * n);
    }
    return SF_OK;
}
