#include "posing.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "completion.h"
#include "reading_contour.h"

/* Default mode: variance (cm²) of a sketched FP across and along its stroke
 * in the completion (chosen by the synthetic-stroke study, README), and the
 * rounds of sliding FPs along their strokes (2: a third changed nothing
 * on held-out noise seeds, README). */
#define SKETCH_NOISE 0.01
#define SKETCH_NOISE_TANGENT 0.02
#define REFINE_ROUNDS 2
#define HELD_NOISE_TANGENT 1e-5

/* The paper completes from the mixture alone; the default lets the
 * interpolating PPCA of the training poses (the dual model's FP space)
 * compete on evidence. */
static const sf_ppca *completion_alternative(const sf_model *m, const sf_pose_request *req)
{
    return req->method == SF_METHOD_DEFAULT ? &m->dual.fp : NULL;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

sf_code sf_poser_init(sf_poser *p, const sf_model *m, sf_error *err)
{
    p->model = m;
    return sf_labeler_init(&p->labeler, m, err);
}

void sf_poser_free(sf_poser *p)
{
    sf_labeler_free(&p->labeler);
}

sf_rest sf_pose_rest(const sf_pose_request *req)
{
    return req->rest != SF_REST_DEFAULT ? req->rest : req->base ? SF_REST_KEEP : SF_REST_INFER;
}

int sf_model_feature_index(const sf_model *m, const char *id)
{
    for (int f = 0; f < m->character.n_features; f++)
        if (strcmp(m->character.features[f].id, id) == 0)
            return f;
    return -1;
}

void sf_pose_result_free(sf_pose_result *r)
{
    for (int s = 0; r->labels && s < r->n_strokes; s++)
        sf_stroke_labels_free(&r->labels[s]);
    free(r->labels);
    free(r->coeffs);
    free(r->fps);
    free(r->vertices);
    free(r->weights);
    memset(r, 0, sizeof *r);
}

/* Merge what the strokes placed into per-FP observations. The paper keeps
 * the highest-emission placement of an FP. The default averages them (a lip
 * corner ends both lip strokes): an FP on one stroke is an observation sure
 * across the stroke and loose along it; one where strokes meet is sure. */
static void merge_placements(const sf_pose_request *req, const sf_pose_result *out,
                             sf_fp_obs *obs, double *weight)
{
    for (int s = 0; s < out->n_strokes; s++)
        for (int j = 0; j < out->labels[s].n_placed; j++) {
            const sf_placed_fp *p = &out->labels[s].placed[j];
            sf_fp_obs *o = &obs[p->feature];
            if (req->method == SF_METHOD_PAPER) {
                if (o->kind == SF_OBS_NONE || p->weight > weight[p->feature]) {
                    o->kind = SF_OBS_VIEW;
                    o->value[0] = p->uv[0];
                    o->value[1] = p->uv[1];
                    weight[p->feature] = p->weight;
                }
                continue;
            }
            double w = weight[p->feature];
            o->kind = SF_OBS_VIEW;
            o->value[0] = (o->value[0] * w + p->uv[0]) / (w + 1.0);
            o->value[1] = (o->value[1] * w + p->uv[1]) / (w + 1.0);
            weight[p->feature] = w + 1.0;
            o->noise = SKETCH_NOISE;
            if (w == 0.0) {
                sf_stroke_curve_tangent(&out->labels[s], p->arc, o->tangent);
                o->noise_tangent = SKETCH_NOISE_TANGENT;
            } else {
                o->noise_tangent = 0.0;
            }
        }
}

/* Move each FP that lies on one stroke to the curve point nearest where
 * the pose fps puts it (between its neighbours on the stroke). */
static void slide_placements(const sf_pose_request *req, sf_pose_result *out, sf_fp_obs *obs,
                             const double *weight, const double *fps)
{
        for (int s = 0; s < out->n_strokes; s++) {
            sf_stroke_labels *l = &out->labels[s];
            double len = 0.0;
            for (int i = 0; i + 1 < l->curve_n; i++)
                len += hypot(l->curve[2 * i + 2] - l->curve[2 * i], l->curve[2 * i + 3] - l->curve[2 * i + 1]);
            for (int j = 0; j < l->n_placed; j++) {
                sf_placed_fp *pf = &l->placed[j];
                if (weight[pf->feature] != 1.0)
                    continue; /* where strokes meet, stay put */
                double lo = j > 0 ? 0.5 * (l->placed[j - 1].arc + pf->arc) : 0.0;
                double hi = j + 1 < l->n_placed ? 0.5 * (pf->arc + l->placed[j + 1].arc) : len;
                double pred[2];
                sf_view_project(&req->view, fps + 3 * pf->feature, pred);
                sf_fp_obs *o = &obs[pf->feature];
                sf_stroke_curve_nearest(l, pred, lo, hi, pf->uv, o->tangent, &pf->arc);
                o->value[0] = pf->uv[0];
                o->value[1] = pf->uv[1];
            }
        }
}

/* Slide every FP that lies on one stroke along it to where the model puts
 * it: complete the pose from the current placements, slide, repeat. Fits
 * the arc-length correspondence to the face. */
static sf_code refine_placements(const sf_poser *p, const sf_pose_request *req,
                                 sf_pose_result *out, sf_fp_obs *obs,
                                 const double *weight, sf_error *err)
{
    const sf_model *m = p->model;
    sf_completion_opts co = {.keep_observed = 0, .alternative = completion_alternative(m, req)};
    for (int it = 0; it < REFINE_ROUNDS; it++) {
        sf_code rc = sf_complete_pose(&m->fp_model, obs, &req->view, &co, out->fps,
                                      &out->component, err);
        if (rc != SF_OK)
            return rc;
        slide_placements(req, out, obs, weight, out->fps);
    }
    return SF_OK;
}

/* A stroke whose FPs its reading places where the pose already has them
 * (within this, cm, on average in the view: about a stroke's own noise)
 * would change nothing: another reading that moves something is preferred.
 * (0.08 here re-reads strokes that were right: stroke-to-curve 0.119 ->
 * 0.137 cm.) */
#define STILL_CM 0.05
/* A keep edit leaves a region whose sketched FPs lie this close (cm, mean
 * across their strokes) to where the base has them: 1.7 times the
 * synthetic strokes' noise, a pixel or two of a hand's. 0.05 left a
 * one-sided smile's far half 0.07 cm off the neutral, 0.065 the right brow
 * of brow_up_left 0.02; 0.09 costs the stroke-to-curve figure 2 %
 * (docs/local-control.md). Placing FPs by their place along the chord
 * put smile_left's far half at 0.081 (0.078 by arc length). */
#define STILL_REGION_CM 0.085

/* Mean distance in the view from the stroke's points nearest each of the
 * n FPs fps to where the base has that FP. */
static double reading_gap(const sf_view *view, const double *base, const sf_stroke *st,
                          const int *fps, int n)
{
    double total = 0.0;
    for (int k = 0; k < n; k++) {
        double at[2], best = INFINITY;
        sf_view_project(view, base + 3 * fps[k], at);
        for (int i = 0; i < st->n; i++) {
            double d = hypot(st->uv[2 * i] - at[0], st->uv[2 * i + 1] - at[1]);
            best = d < best ? d : best;
        }
        total += best;
    }
    return n ? total / n : 0.0;
}

/* Does another stroke than s place one of the n FPs fps? */
static int claimed_elsewhere(const sf_pose_result *out, int s, const int *fps, int n)
{
    for (int o = 0; o < out->n_strokes; o++)
        for (int j = 0; o != s && j < out->labels[o].n_placed; j++)
            for (int k = 0; k < n; k++)
                if (out->labels[o].placed[j].feature == fps[k])
                    return 1;
    return 0;
}

/* The user drew because something should move: a stroke read as a feature
 * already where it is drawn (the upper lid drawn down onto the lower one,
 * to close the eye, read as the lower lid) is read instead as the first of
 * its alternatives in the same region, at least as long and placed by no
 * other stroke, that it moves. forced receives the readings (group -1: as
 * labelled); 1 if any changed. fps: room for n_features FP indices. */
static int prefer_change(const sf_poser *p, const sf_pose_request *req, const double *base,
                         const sf_pose_result *out, sf_reading *forced, int *fps)
{
    const sf_model *m = p->model;
    const sf_regions *rs = &m->regions;
    int changed = 0;
    for (int s = 0; s < out->n_strokes; s++) {
        const sf_stroke_labels *l = &out->labels[s];
        forced[s] = req->labels ? req->labels[s] : (sf_reading){.group = -1};
        if (forced[s].group >= 0 || l->n_alternatives < 2 || l->n_placed == 0)
            continue;
        int n = sf_reading_fps(&m->character, &l->alternatives[0].reading, fps);
        if (reading_gap(&req->view, base, &req->strokes[s], fps, n) > STILL_CM)
            continue;
        int region = rs->fp_region[l->placed[0].feature];
        for (int a = 1; a < l->n_alternatives; a++) {
            const sf_reading *r = &l->alternatives[a].reading;
            n = sf_reading_fps(&m->character, r, fps);
            if (rs->fp_region[r->first] != region || n < l->n_placed ||
                reading_gap(&req->view, base, &req->strokes[s], fps, n) <= STILL_CM ||
                claimed_elsewhere(out, s, fps, n))
                continue;
            forced[s] = *r;
            changed = 1;
            break;
        }
    }
    return changed;
}

/* Label again where prefer_change reads a stroke otherwise. Only a request
 * whose strokes would change nothing costs the ranking of alternatives. */
static sf_code read_for_change(const sf_poser *p, const sf_pose_request *req,
                               const double *base, sf_pose_result *out, sf_error *err)
{
    const sf_model *m = p->model;
    /* Only when no stroke changes anything: in a sketch of many strokes,
     * one drawn where the face already is says "this stays". */
    for (int s = 0; s < out->n_strokes; s++) {
        const sf_stroke_labels *l = &out->labels[s];
        if ((req->labels && req->labels[s].group >= 0) || l->n_placed == 0)
            return SF_OK;
        double total = 0.0;
        for (int j = 0; j < l->n_placed; j++) {
            double at[2];
            sf_view_project(&req->view, base + 3 * l->placed[j].feature, at);
            total += hypot(l->placed[j].uv[0] - at[0], l->placed[j].uv[1] - at[1]);
        }
        if (total / l->n_placed > STILL_CM)
            return SF_OK;
    }
    sf_stroke_labels *ranked = calloc((size_t)out->n_strokes, sizeof *ranked);
    sf_reading *forced = calloc((size_t)out->n_strokes, sizeof *forced);
    int *fps = malloc(sizeof *fps * (size_t)m->character.n_features);
    sf_code rc = ranked && forced && fps ? SF_OK
                                         : sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
    if (rc == SF_OK && !req->want_alternatives)
        rc = sf_label_strokes_forced(&p->labeler, &req->view, req->strokes, out->n_strokes,
                                     req->method, req->labels, 1, ranked, err);
    const sf_pose_result with = {.n_strokes = out->n_strokes,
                                 .labels = req->want_alternatives ? out->labels : ranked};
    if (rc == SF_OK && prefer_change(p, req, base, &with, forced, fps)) {
        for (int s = 0; s < out->n_strokes; s++)
            sf_stroke_labels_free(&out->labels[s]);
        rc = sf_label_strokes_forced(&p->labeler, &req->view, req->strokes, out->n_strokes,
                                     req->method, forced, req->want_alternatives, out->labels,
                                     err);
    }
    for (int s = 0; ranked && s < out->n_strokes; s++)
        sf_stroke_labels_free(&ranked[s]);
    free(ranked);
    free(forced);
    free(fps);
    return rc;
}

/* The request's explicit FPs as exact observations (they win over strokes,
 * FPs given in 3-D over those dragged in the view). */
static void add_fixed(const sf_pose_request *req, sf_fp_obs *obs)
{
    for (int i = 0; i < req->n_dragged; i++) {
        sf_fp_obs *o = &obs[req->dragged[i].feature];
        *o = (sf_fp_obs){.kind = SF_OBS_VIEW, .dragged = 1};
        o->value[0] = req->dragged[i].uv[0];
        o->value[1] = req->dragged[i].uv[1];
    }
    for (int i = 0; i < req->n_fixed; i++) {
        sf_fp_obs *o = &obs[req->fixed[i].feature];
        o->kind = SF_OBS_FULL;
        memcpy(o->value, req->fixed[i].xyz, sizeof o->value);
        o->noise = 0.0;
    }
}

/* Whether region r is only sketched, its strokes passing where it already
 * is: its sketched FPs' mean distance across their strokes from the base
 * below STILL_REGION_CM. */
static int drawn_where_it_is(const sf_regions *rs, int r, const sf_view *view,
                             const sf_fp_obs *obs, const double *fps)
{
    double total = 0.0;
    int n = 0;
    for (int i = 0; i < rs->r[r].n_fps; i++) {
        int f = rs->r[r].fps[i];
        if (obs[f].kind == SF_OBS_FULL || obs[f].dragged)
            return 0;
        if (obs[f].kind != SF_OBS_VIEW)
            continue;
        double at[2], t[2] = {1, 0};
        sf_view_project(view, fps + 3 * f, at);
        if (obs[f].noise_tangent > 0.0)
            t[0] = obs[f].tangent[0], t[1] = obs[f].tangent[1];
        total += fabs(-t[1] * (obs[f].value[0] - at[0]) + t[0] * (obs[f].value[1] - at[1]));
        n++;
    }
    return n > 0 && total / n < STILL_REGION_CM;
}

/* "rest": "keep": every region the observations touch is edited from the
 * base (regions.h), the others stay exactly as the base has them. fps
 * holds the base and receives the pose; coeffs (may be NULL) the base's
 * region coefficients, and receives the edit's added.
 * A region drawn where it is stays too, beside one that moves: the far half
 * of a stroke along both lips that lifts one corner leaves its side as it
 * was. Where every region drawn is where it is, the strokes are a small
 * correction, made: the user drew because something should move (one
 * stroke to its posed curve 0.108 -> 0.105 cm). */
static sf_code edit_regions(const sf_poser *p, const sf_pose_request *req, const sf_fp_obs *obs,
                            double *fps, double *coeffs, sf_error *err)
{
    const sf_regions *rs = &p->model->regions;
    enum { UNTOUCHED, MOVES, STILL };
    unsigned char *state = malloc((size_t)rs->n + 1);
    if (!state)
        return sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
    int any_moves = 0;
    for (int r = 0; r < rs->n; r++) {
        int touched = 0;
        for (int i = 0; i < rs->r[r].n_fps && !touched; i++)
            touched = obs[rs->r[r].fps[i]].kind != SF_OBS_NONE;
        state[r] = !touched                                            ? UNTOUCHED
                   : drawn_where_it_is(rs, r, &req->view, obs, fps) ? STILL
                                                                        : MOVES;
        any_moves |= state[r] == MOVES;
    }
    sf_code rc = SF_OK;
    for (int r = 0; r < rs->n && rc == SF_OK; r++)
        if (state[r] == MOVES || (state[r] == STILL && !any_moves))
            rc = sf_region_keep(rs, r, &req->view, obs, req->pinned, fps,
                                coeffs ? coeffs + (size_t)r * rs->n_ex : NULL, err);
    free(state);
    return rc;
}

/* Where a keep request's strokes put their FPs: the observations and each
 * stroke's placements, saved to try another way of placing them. */
typedef struct placements {
    sf_fp_obs *obs;
    sf_placed_fp *placed;
} placements;

static int placements_alloc(const sf_model *m, const sf_pose_result *out, placements *pl)
{
    size_t n = 0;
    for (int s = 0; s < out->n_strokes; s++)
        n += (size_t)out->labels[s].n_placed;
    pl->obs = malloc(sizeof *pl->obs * (size_t)m->character.n_features);
    pl->placed = malloc(sizeof *pl->placed * (n ? n : 1));
    return pl->obs && pl->placed;
}

/* copy 1: into pl; 0: back from it. */
static void placements_copy(const sf_model *m, sf_pose_result *out, sf_fp_obs *obs,
                            placements *pl, int save)
{
    size_t nf = (size_t)m->character.n_features, at = 0;
    memcpy(save ? pl->obs : obs, save ? obs : pl->obs, sizeof *obs * nf);
    for (int s = 0; s < out->n_strokes; s++) {
        sf_stroke_labels *l = &out->labels[s];
        size_t bytes = sizeof *l->placed * (size_t)l->n_placed;
        memcpy(save ? pl->placed + at : l->placed, save ? l->placed : pl->placed + at, bytes);
        at += (size_t)l->n_placed;
    }
}

/* How far the strokes lie from their features' contours once the base is
 * edited with obs (summed over strokes; -1 where a feature has none).
 * fps: scratch, receives the edited FPs. */
static double contour_misfit(const sf_poser *p, const sf_pose_request *req, const double *base,
                             const sf_pose_result *out, const sf_fp_obs *obs, double *fps,
                             sf_error *err, sf_code *rc)
{
    const sf_model *m = p->model;
    memcpy(fps, base, sizeof *fps * 3 * (size_t)m->character.n_features);
    if ((*rc = edit_regions(p, req, obs, fps, NULL, err)) != SF_OK)
        return -1.0;
    double total = 0.0;
    for (int s = 0; s < out->n_strokes; s++) {
        if (out->labels[s].n_placed == 0)
            continue;
        const sf_stroke_labels *l = &out->labels[s];
        sf_reading r = sf_reading_of_sequence(&m->character, l->placed[0].feature,
                                              l->n_placed > 1 ? l->placed[1].feature : -1,
                                              l->placed[l->n_placed - 1].feature);
        double d = sf_reading_contour_distance(m, &r, fps, &req->view, &req->strokes[s]);
        if (d < 0.0)
            return -1.0;
        total += d;
    }
    return total;
}

/* Where each stroke's FPs sit along it, two ways: slid to where the edit
 * itself puts them, or to where the whole-face model does, then held
 * there. The edit alone lets an FP that is loose along its stroke stay
 * near the base (the least change), so a jaw opening drawn as a deep lower
 * lip keeps the lip's side FPs up by the corners (jaw_open's outer lower
 * lip 0.30 cm from its stroke); the whole-face model knows where an open
 * lip's FPs go, and misplaces others (a closing lid). Each is scored by
 * how far the strokes then lie from their contours, and the closer kept. */
static sf_code place_on_strokes(const sf_poser *p, const sf_pose_request *req,
                                const double *base, sf_pose_result *out, sf_fp_obs *obs,
                                const double *weight, sf_error *err)
{
    const sf_model *m = p->model;
    size_t n3 = 3 * (size_t)m->character.n_features;
    placements start = {0}, by_edit = {0};
    sf_code rc = SF_OK;
    if (!placements_alloc(m, out, &start) || !placements_alloc(m, out, &by_edit)) {
        rc = sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
        goto done;
    }
    placements_copy(m, out, obs, &start, 1);
    for (int it = 0; it < REFINE_ROUNDS; it++) {
        memcpy(out->fps, base, sizeof *out->fps * n3);
        if ((rc = edit_regions(p, req, obs, out->fps, NULL, err)) != SF_OK)
            goto done;
        slide_placements(req, out, obs, weight, out->fps);
    }
    double edit_misfit = contour_misfit(p, req, base, out, obs, out->fps, err, &rc);
    if (rc != SF_OK || edit_misfit < 0.0)
        goto done;
    placements_copy(m, out, obs, &by_edit, 1);
    placements_copy(m, out, obs, &start, 0);
    /* The whole-face model failing (a singular fit) leaves the edit's. */
    sf_error model_err = {0};
    if ((rc = refine_placements(p, req, out, obs, weight, &model_err)) != SF_OK) {
        placements_copy(m, out, obs, &by_edit, 0);
        if (rc == SF_ERR_NOMEM)
            sf_fail(err, rc, "%s", model_err.message);
        else
            rc = SF_OK;
        goto done;
    }
    for (int f = 0; f < m->character.n_features; f++)
        if (obs[f].noise_tangent > 0.0)
            obs[f].noise_tangent = HELD_NOISE_TANGENT;
    double model_misfit = contour_misfit(p, req, base, out, obs, out->fps, err, &rc);
    if (rc == SF_OK && !(model_misfit >= 0.0 && model_misfit < edit_misfit))
        placements_copy(m, out, obs, &by_edit, 0);
done:
    free(start.obs), free(start.placed), free(by_edit.obs), free(by_edit.placed);
    return rc;
}

/* base: the base's FPs (its origin's with its coefficients). */
static sf_code pose_keep(const sf_poser *p, const sf_pose_request *req, const double *base,
                         sf_pose_result *out, sf_fp_obs *obs, const double *weight, sf_error *err)
{
    const sf_model *m = p->model;
    size_t n3 = 3 * (size_t)m->character.n_features, nz = sf_regions_n_coeffs(&m->regions);
    sf_code rc;
    if (req->method == SF_METHOD_DEFAULT && out->n_strokes > 0 &&
        (rc = place_on_strokes(p, req, base, out, obs, weight, err)) != SF_OK)
        return rc;
    add_fixed(req, obs);
    memcpy(out->fps, base, sizeof *out->fps * n3);
    out->component = -1;
    if (!(out->coeffs = calloc(nz ? nz : 1, sizeof *out->coeffs)))
        return sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
    if (req->base_coeffs)
        memcpy(out->coeffs, req->base_coeffs, sizeof *out->coeffs * nz);
    if ((rc = edit_regions(p, req, obs, out->fps, out->coeffs, err)) != SF_OK || !req->want_mesh)
        return rc;
    /* The mesh of the edited coefficients, as a session re-poses it. */
    if (!(out->vertices = malloc(sizeof *out->vertices * 3 * (size_t)m->character.n_vertices)))
        return sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
    return sf_pose_layered(m, req->base, out->coeffs, NULL, out->vertices, err);
}

sf_code sf_pose_layered(const sf_model *m, const double *origin, const double *coeffs,
                        double *fps, double *vertices, sf_error *err)
{
    const sf_regions *rs = &m->regions;
    size_t n3 = 3 * (size_t)m->character.n_features, nv3 = 3 * (size_t)m->character.n_vertices;
    if (origin && !memcmp(origin, m->fp_poses, sizeof *origin * n3))
        origin = NULL;
    if (fps)
        memcpy(fps, origin ? origin : m->fp_poses, sizeof *fps * n3);
    if (vertices) {
        sf_code rc;
        if (!origin)
            memcpy(vertices, m->neutral, sizeof *vertices * nv3);
        else if ((rc = sf_model_fps_to_mesh(m, origin, vertices, err)) != SF_OK)
            return rc;
    }
    for (int r = 0; coeffs && fps && r < rs->n; r++)
        sf_region_add_fps(rs, r, coeffs + (size_t)r * rs->n_ex, fps);
    return coeffs && vertices ? sf_regions_add_mesh(rs, coeffs, vertices, err) : SF_OK;
}

static int in_range(double v) { return isfinite(v) && fabs(v) <= SF_MAX_COORD_CM; }

/* Every finite coordinate within SF_MAX_COORD_CM (the non-finite ones are
 * refused where they are read, with their own messages; the labelling
 * checks the strokes). */
static sf_code check_range(const sf_model *m, const sf_pose_request *req, sf_error *err)
{
    for (int i = 0; req->fixed && i < req->n_fixed && i <= m->character.n_features; i++)
        for (int c = 0; c < 3; c++)
            if (isfinite(req->fixed[i].xyz[c]) && !in_range(req->fixed[i].xyz[c]))
                return sf_fail(err, SF_ERR_INVALID,
                               "a given feature point lies beyond %g cm", SF_MAX_COORD_CM);
    for (int i = 0; req->dragged && i < req->n_dragged && i <= m->character.n_features; i++)
        for (int c = 0; c < 2; c++)
            if (isfinite(req->dragged[i].uv[c]) && !in_range(req->dragged[i].uv[c]))
                return sf_fail(err, SF_ERR_INVALID,
                               "a dragged feature point lies beyond %g cm", SF_MAX_COORD_CM);
    for (int j = 0; req->base && j < 3 * m->character.n_features; j++)
        if (!in_range(req->base[j]))
            return sf_fail(err, SF_ERR_INVALID,
                           "the base's feature points must be finite and within %g cm",
                           SF_MAX_COORD_CM);
    return SF_OK;
}

/* The pose is finite, or the request is refused before anyone sees it. */
static sf_code check_finite(const sf_model *m, const sf_pose_result *out, sf_error *err)
{
    for (int j = 0; j < 3 * m->character.n_features; j++)
        if (!isfinite(out->fps[j]))
            return sf_fail(err, SF_ERR_NUMERIC, "the pose came out non-finite (an FP)");
    for (size_t j = 0; out->vertices && j < 3 * (size_t)m->character.n_vertices; j++)
        if (!isfinite(out->vertices[j]))
            return sf_fail(err, SF_ERR_NUMERIC, "the pose came out non-finite (a vertex)");
    for (int t = 0; out->weights && t < m->morph.n_targets; t++)
        if (!isfinite(out->weights[t]))
            return sf_fail(err, SF_ERR_NUMERIC, "the pose came out non-finite (a weight)");
    return SF_OK;
}

/* The result's morph weights: an infer pose is its FPs through the global
 * map, a kept one its base's origin with the coefficients. */
static sf_code pose_weights(const sf_model *m, const sf_pose_request *req, sf_pose_result *out,
                            sf_error *err)
{
    if (!(out->weights = malloc(sizeof *out->weights * (m->morph.n_targets + 1))))
        return sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
    if (out->coeffs)
        return sf_morph_weights(m, req->base, out->coeffs, out->weights, err);
    return sf_morph_weights(m, out->fps, NULL, out->weights, err);
}

sf_code sf_pose(const sf_poser *p, const sf_pose_request *req,
                sf_pose_result *out, sf_error *err)
{
    const sf_model *m = p->model;
    int nf = m->character.n_features;
    memset(out, 0, sizeof *out);
    if (req->n_strokes < 0 || req->n_strokes > SF_MAX_STROKES || (req->n_strokes > 0 && !req->strokes))
        return sf_fail(err, SF_ERR_INVALID, "at most %d strokes per request", SF_MAX_STROKES);
    if (req->n_fixed < 0 || req->n_fixed > nf || (req->n_fixed > 0 && !req->fixed))
        return sf_fail(err, SF_ERR_INVALID, "at most %d feature points per request", nf);
    sf_code bad = check_range(m, req, err);
    if (bad != SF_OK)
        return bad;
    if (req->n_dragged < 0 || req->n_dragged > nf || (req->n_dragged > 0 && !req->dragged))
        return sf_fail(err, SF_ERR_INVALID, "at most %d dragged feature points per request", nf);
    if (req->n_strokes == 0 && req->n_fixed == 0 && req->n_dragged == 0)
        return sf_fail(err, SF_ERR_INVALID, "request has neither strokes nor feature points");
    for (int i = 0; i < req->n_dragged; i++) {
        if (req->dragged[i].feature < 0 || req->dragged[i].feature >= nf)
            return sf_fail(err, SF_ERR_INVALID, "dragged feature point index %d out of range",
                           req->dragged[i].feature);
        if (!isfinite(req->dragged[i].uv[0]) || !isfinite(req->dragged[i].uv[1]))
            return sf_fail(err, SF_ERR_INVALID, "feature point %s: dragged to a point that is not finite",
                           m->character.features[req->dragged[i].feature].id);
    }
    for (int i = 0; i < req->n_fixed; i++) {
        if (req->fixed[i].feature < 0 || req->fixed[i].feature >= nf)
            return sf_fail(err, SF_ERR_INVALID, "feature point index %d out of range",
                           req->fixed[i].feature);
        for (int j = 0; j < 3; j++)
            if (!isfinite(req->fixed[i].xyz[j]))
                return sf_fail(err, SF_ERR_INVALID, "feature point %s: coordinate is not a finite number",
                               m->character.features[req->fixed[i].feature].id);
    }
    sf_fp_obs *obs = calloc(nf, sizeof *obs);
    double *weight = calloc(nf, sizeof *weight);
    /* The base's FPs: its origin's, with its region coefficients on top. */
    double *layered = req->base_coeffs ? malloc(sizeof *layered * 3 * nf) : NULL;
    const double *base = layered ? layered : req->base ? req->base : m->fp_poses;
    out->fps = malloc(sizeof *out->fps * 3 * nf);
    out->labels = calloc(req->n_strokes + 1, sizeof *out->labels);
    sf_code rc = SF_OK;
    if (!obs || !weight || !out->fps || !out->labels || (req->base_coeffs && !layered)) {
        rc = sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
        goto done;
    }
    if (layered && (rc = sf_pose_layered(m, req->base, req->base_coeffs, layered, NULL, err)) !=
                       SF_OK)
        goto done;
    double t0 = now();
    if (req->n_strokes > 0) {
        rc = sf_label_strokes_forced(&p->labeler, &req->view, req->strokes, req->n_strokes,
                                     req->method, req->labels, req->want_alternatives,
                                     out->labels, err);
        if (rc != SF_OK)
            goto done;
        out->n_strokes = req->n_strokes;
        if (req->method == SF_METHOD_DEFAULT &&
            (rc = read_for_change(p, req, base, out, err)) != SF_OK)
            goto done;
    }
    double t1 = now();
    out->stage_seconds[0] = t1 - t0;
    merge_placements(req, out, obs, weight);
    if (sf_pose_rest(req) == SF_REST_KEEP) {
        rc = pose_keep(p, req, base, out, obs, weight, err);
        double t2 = now();
        out->stage_seconds[1] = t2 - t1; /* the mesh is part of the edit */
        goto done;
    }
    if (req->method == SF_METHOD_DEFAULT && out->n_strokes > 0 &&
        (rc = refine_placements(p, req, out, obs, weight, err)) != SF_OK)
        goto done;
    add_fixed(req, obs);
    sf_completion_opts co = {.keep_observed = 1, .alternative = completion_alternative(m, req)};
    if ((rc = sf_complete_pose(&m->fp_model, obs, &req->view, &co, out->fps,
                               &out->component, err)) != SF_OK)
        goto done;
    double t2 = now();
    out->stage_seconds[1] = t2 - t1;
    if (req->want_mesh) {
        out->vertices = malloc(sizeof *out->vertices * 3 * m->character.n_vertices);
        if (!out->vertices)
            rc = sf_fail(err, SF_ERR_NOMEM, "posing: out of memory");
        else
            rc = sf_model_fps_to_mesh(m, out->fps, out->vertices, err);
        out->stage_seconds[2] = now() - t2;
    }
done:
    if (rc == SF_OK && req->want_weights)
        rc = pose_weights(m, req, out, err);
    if (rc == SF_OK)
        rc = check_finite(m, out, err);
    free(obs);
    free(weight);
    free(layered);
    if (rc != SF_OK)
        sf_pose_result_free(out);
    return rc;
}
