/* Keyframe animation (Gunnarsson & Maddock 2010, §5): keyframes are full FP
 * poses (3·n_features coordinates, 138 for the bundled characters) at times
 * in seconds, joined by a cardinal spline and sampled into frames.
 *
 * The spline. On [t_i, t_{i+1}], with h = t_{i+1} − t_i and s = (t − t_i)/h,
 *   p(t) = h00(s) p_i + h10(s) h m_i + h01(s) p_{i+1} + h11(s) h m_{i+1}
 * (cubic Hermite basis), with the non-uniform cardinal tangents
 *   m_i = (1 − c) (p_{i+1} − p_{i−1}) / (t_{i+1} − t_{i−1})
 * for the tension c ∈ [0, 1) (0: Catmull-Rom). End tangents duplicate the
 * end points (p_{−1} = p_0 at t_{−1} = t_0, likewise at the far end), which
 * is the one-sided difference m_0 = (1 − c)(p_1 − p_0)/(t_1 − t_0); with two
 * keyframes and c = 0 the curve is the straight line between them. The curve
 * passes through every keyframe, is C1 at interior keyframes, and is held
 * constant before the first and after the last keyframe (one keyframe: a
 * constant).
 *
 * Every such point is a weighted sum Σ_i w_i(t) p_i with Σ_i w_i(t) = 1
 * (the Hermite value weights sum to 1, the tangent weights to 0; weights can
 * be negative or exceed 1 where the curve overshoots). Because the model's
 * FP → mesh map is affine (one mapping component, train option k_map = 1,
 * the default), mesh(Σ w_i p_i) = Σ w_i mesh(p_i): frames can be exported as
 * weights over keyframe meshes (gltf_animation.h). */
#ifndef SF_ANIMATION_H
#define SF_ANIMATION_H

#include "character.h"
#include "sf_error.h"

#define SF_ANIM_MAX_KEYFRAMES 256
#define SF_ANIM_MAX_FRAMES 10000
#define SF_ANIM_MAX_FPS 240.0
#define SF_ANIM_DEFAULT_FPS 24.0

/* How the curve leaves a keyframe for the next one: the cardinal spline
 * (the paper's), a straight line, or held until the next keyframe; and an
 * easing of the segment's time (in: s², out: 1 − (1 − s)², in_out:
 * s²(3 − 2s)), applied before either curve. */
typedef enum sf_interp { SF_INTERP_SPLINE = 0, SF_INTERP_LINEAR, SF_INTERP_HOLD } sf_interp;
typedef enum sf_ease { SF_EASE_NONE = 0, SF_EASE_IN, SF_EASE_OUT, SF_EASE_IN_OUT } sf_ease;
typedef struct sf_key_timing {
    unsigned char interp, ease; /* sf_interp, sf_ease */
} sf_key_timing;

/* Names on the wire ("spline", "linear", "hold"; "none", "in", "out",
 * "in_out") and back (-1: unknown). */
const char *sf_interp_name(int interp);
const char *sf_ease_name(int ease);
int sf_interp_parse(const char *name);
int sf_ease_parse(const char *name);

/* Keyframes: n times (seconds) and n rows of dim values each. */
typedef struct sf_keyframes {
    int n, dim;
    double tension;              /* c ∈ [0, 1) */
    double *times;               /* n */
    double *values;              /* n × dim */
    char (*labels)[SF_NAME_LEN]; /* n names (may be empty), e.g. the pose */
    /* NULL, or n × 3·n_vertices: each keyframe's own mesh, used instead of
     * the model's mesh of its FPs (a session's keyframes, whose poses have
     * region coefficients: posing.h, sf_pose_layered). Its maker sorts. */
    double *meshes;
    /* NULL, or n × n_weights: each keyframe's morph weights (morph_basis.h)
     * where its mesh is not its FPs' (a session's, as meshes above). */
    int n_weights;
    float *weights;
    /* NULL, or n: how the curve leaves each keyframe (NULL: spline, no
     * easing, everywhere). sf_keyframes_sort moves it with its keyframe. */
    sf_key_timing *timing;
} sf_keyframes;

/* Allocate n zeroed keyframes of dim values, tension 0. n in
 * [1, SF_ANIM_MAX_KEYFRAMES]. On failure k is left zeroed. */
sf_code sf_keyframes_alloc(sf_keyframes *k, int n, int dim, sf_error *err);

/* Sort by time (stable, labels and values follow) and validate: times and
 * values finite, no two keyframes at the same time, tension in [0, 1). The
 * message names the keyframes at fault by their index before sorting. */
sf_code sf_keyframes_sort(sf_keyframes *k, sf_error *err);

void sf_keyframes_free(sf_keyframes *k);

/* Check what the spline needs: 1 ≤ n ≤ SF_ANIM_MAX_KEYFRAMES, times finite
 * and strictly increasing, tension in [0, 1). */
sf_code sf_spline_check(const double *times, int n, double tension, sf_error *err);

/* The n weights w (Σ w = 1) of the keyframes in the curve's point at time t
 * (finite; clamped to [times[0], times[n−1]]). Times as sf_spline_check. */
sf_code sf_spline_weights(const double *times, int n, double tension, double t,
                          double *w, sf_error *err);

/* out[dim] = Σ_i w_i values[i]: a point from weights (n of them). */
void sf_spline_blend(const double *w, int n, const double *values, int dim, double *out);

/* The curve through sorted keyframes k at time t into out (k->dim values). */
sf_code sf_spline_sample(const sf_keyframes *k, double t, double *out, sf_error *err);

/* Frames at fps from the first to the last keyframe time inclusive: frame j
 * at t_0 + j/fps for j < n_frames − 1 and the last frame at t_last exactly,
 * n_frames = 1 + ceil((t_last − t_0)·fps − 0.001) (at least 2 when the
 * keyframes span any time; the 0.001 frame slack keeps a rounding error
 * from adding a frame a hair before the last). One keyframe gives one frame. */
typedef struct sf_anim_frames {
    int n_frames, n_keys;
    double fps;
    double *times;   /* n_frames, strictly increasing */
    double *weights; /* n_frames × n_keys: row j = sf_spline_weights(times[j]) */
} sf_anim_frames;

/* How many frames sf_animation_frames gives for keyframe times t0 ≤ t1 at
 * fps; refuses fps outside (0, SF_ANIM_MAX_FPS] and more than
 * SF_ANIM_MAX_FRAMES frames. */
sf_code sf_animation_frame_count(double t0, double t1, double fps, int *n_frames,
                                 sf_error *err);

/* Sample the spline over times (n, as sf_spline_check) at fps into out
 * (the caller frees with sf_anim_frames_free; zeroed on failure). */
sf_code sf_animation_frames(const double *times, int n, double tension, double fps,
                            sf_anim_frames *out, sf_error *err);

/* The same with each keyframe's timing (n entries, or NULL: the spline). */
sf_code sf_animation_frames_timed(const double *times, const sf_key_timing *timing, int n,
                                  double tension, double fps, sf_anim_frames *out, sf_error *err);

/* The n weights at t with timing (as sf_spline_weights when NULL). */
sf_code sf_timed_weights(const double *times, const sf_key_timing *timing, int n, double tension,
                         double t, double *w, sf_error *err);

void sf_anim_frames_free(sf_anim_frames *f);

#endif
