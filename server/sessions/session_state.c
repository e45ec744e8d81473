#include "session_state.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* 2: with the rest mode, pins, forced readings, origin and region
 * coefficients (a trailing section); 1 is still read. */
#define STATE_VERSION 2u

void sf_session_state_free(sf_session_state *s)
{
    if (!s)
        return;
    for (int k = 0; k < s->n_keys; k++) {
        free(s->keys[k].fps);
        free(s->keys[k].origin);
        free(s->keys[k].coeffs);
    }
    free(s->keys);
    for (int k = 0; k < s->n_poses; k++) {
        free(s->poses[k].fps);
        free(s->poses[k].origin);
        free(s->poses[k].coeffs);
    }
    free(s->poses);
    for (int k = 0; k < s->n_drawn; k++)
        free(s->drawn[k].uv);
    free(s->drawn);
    free(s->dragged_mask);
    free(s->dragged_uv);
    free(s->pins);
    free(s->stroke_n);
    free(s->points);
    free(s->labels);
    free(s->fixed_mask);
    free(s->fixed);
    free(s->pinned);
    free(s->base_coeffs);
    free(s->origin);
    free(s->coeffs);
    free(s->fps);
    free(s);
}

static void *dup(const void *p, size_t n)
{
    void *q = malloc(n ? n : 1);
    if (q && n)
        memcpy(q, p, n);
    return q;
}

sf_session_state *sf_session_state_new(int n_features, const double *neutral_fps, int n_coeffs)
{
    sf_session_state *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->n_fp3 = 3 * n_features;
    s->n_coeffs = n_coeffs;
    sf_view_named("front", &s->view, NULL);
    s->rest = SF_REST_KEEP;
    s->fixed_mask = calloc((size_t)n_features, 1);
    s->pinned = calloc((size_t)n_features, 1);
    s->pins = calloc((size_t)n_features, 1);
    s->dragged_mask = calloc((size_t)n_features, 1);
    s->dragged_uv = calloc(2 * (size_t)n_features, sizeof *s->dragged_uv);
    s->poses = malloc(sizeof *s->poses);
    s->drawn = malloc(sizeof *s->drawn);
    s->fixed = calloc((size_t)s->n_fp3, sizeof *s->fixed);
    s->fps = dup(neutral_fps, sizeof *s->fps * (size_t)s->n_fp3);
    s->origin = dup(neutral_fps, sizeof *s->origin * (size_t)s->n_fp3);
    s->base_coeffs = calloc((size_t)n_coeffs + 1, sizeof *s->base_coeffs);
    s->coeffs = calloc((size_t)n_coeffs + 1, sizeof *s->coeffs);
    s->stroke_n = malloc(sizeof *s->stroke_n);
    s->labels = malloc(sizeof *s->labels);
    s->points = malloc(sizeof *s->points);
    s->keys = malloc(sizeof *s->keys);
    s->component = -1;
    s->next_key_id = 1;
    if (!s->pins || !s->dragged_mask || !s->dragged_uv || !s->poses || !s->drawn ||
        !s->fixed_mask || !s->pinned || !s->fixed || !s->fps || !s->origin || !s->base_coeffs ||
        !s->coeffs || !s->stroke_n || !s->labels || !s->points || !s->keys) {
        sf_session_state_free(s);
        return NULL;
    }
    return s;
}

sf_session_state *sf_session_state_copy(const sf_session_state *o)
{
    sf_session_state *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    *s = *o;
    int nf = o->n_fp3 / 3;
    size_t fp = sizeof(double) * (size_t)o->n_fp3, z = sizeof(double) * (size_t)o->n_coeffs;
    s->stroke_n = dup(o->stroke_n, sizeof *s->stroke_n * (size_t)o->n_strokes);
    s->labels = dup(o->labels, sizeof *s->labels * (size_t)o->n_strokes);
    s->points = dup(o->points, sizeof *s->points * 2 * (size_t)o->n_points);
    s->fixed_mask = dup(o->fixed_mask, (size_t)nf);
    s->pinned = dup(o->pinned, (size_t)nf);
    s->pins = dup(o->pins, (size_t)nf);
    s->dragged_mask = dup(o->dragged_mask, (size_t)nf);
    s->dragged_uv = dup(o->dragged_uv, sizeof(double) * 2 * (size_t)nf);
    s->poses = calloc((size_t)o->n_poses + 1, sizeof *s->poses);
    s->drawn = calloc((size_t)o->n_drawn + 1, sizeof *s->drawn);
    s->fixed = dup(o->fixed, fp);
    s->fps = dup(o->fps, fp);
    s->origin = dup(o->origin, fp);
    s->base_coeffs = dup(o->base_coeffs, z);
    s->coeffs = dup(o->coeffs, z);
    s->keys = calloc((size_t)o->n_keys + 1, sizeof *s->keys);
    int ok = s->stroke_n && s->labels && s->points && s->fixed_mask && s->pinned && s->fixed &&
             s->fps && s->origin && s->base_coeffs && s->coeffs && s->keys && s->pins &&
             s->dragged_mask && s->dragged_uv && s->poses && s->drawn;
    if (!s->poses)
        s->n_poses = 0;
    if (!s->drawn)
        s->n_drawn = 0;
    for (int k = 0; ok && k < o->n_drawn; k++) {
        s->drawn[k] = o->drawn[k];
        size_t bytes = sizeof(double) * 2 * (size_t)o->drawn[k].n;
        ok = (s->drawn[k].uv = dup(o->drawn[k].uv, bytes)) != NULL;
    }
    for (int k = 0; ok && k < o->n_poses; k++) {
        s->poses[k] = o->poses[k];
        s->poses[k].fps = dup(o->poses[k].fps, fp);
        s->poses[k].origin = dup(o->poses[k].origin, fp);
        s->poses[k].coeffs = dup(o->poses[k].coeffs, z);
        ok = s->poses[k].fps && s->poses[k].origin && s->poses[k].coeffs;
    }
    for (int k = 0; ok && k < o->n_keys; k++) {
        s->keys[k] = o->keys[k];
        s->keys[k].fps = dup(o->keys[k].fps, fp);
        s->keys[k].origin = dup(o->keys[k].origin, fp);
        s->keys[k].coeffs = dup(o->keys[k].coeffs, z);
        ok = s->keys[k].fps && s->keys[k].origin && s->keys[k].coeffs;
    }
    if (!ok) {
        if (!s->keys)
            s->n_keys = 0;
        sf_session_state_free(s);
        return NULL;
    }
    return s;
}

static int same_view(const sf_view *a, const sf_view *b)
{
    for (int i = 0; i < 3; i++)
        if (fabs(a->right[i] - b->right[i]) > 1e-9 || fabs(a->up[i] - b->up[i]) > 1e-9)
            return 0;
    return 1;
}

int sf_session_state_add_strokes(sf_session_state *s, const sf_view *v, int n_strokes,
                                 const sf_stroke *strokes, const sf_reading *labels,
                                 const sf_pose_result *placed)
{
    if (s->n_strokes && !same_view(&s->view, v)) {
        /* A new view: what the old strokes placed stays where it is. */
        for (int k = 0; placed && k < placed->n_strokes; k++)
            for (int j = 0; j < placed->labels[k].n_placed; j++) {
                int f = placed->labels[k].placed[j].feature;
                s->fixed_mask[f] = 1;
                memcpy(s->fixed + 3 * f, s->fps + 3 * f, sizeof(double) * 3);
            }
        s->n_strokes = s->n_points = 0;
    }
    s->view = *v;
    if (s->n_strokes + n_strokes > SF_MAX_STROKES)
        return -1;
    int add = 0;
    for (int k = 0; k < n_strokes; k++)
        add += strokes[k].n;
    int *sn = realloc(s->stroke_n, sizeof *sn * (size_t)(s->n_strokes + n_strokes));
    if (!sn)
        return -1;
    s->stroke_n = sn;
    sf_reading *lb = realloc(s->labels, sizeof *lb * (size_t)(s->n_strokes + n_strokes));
    if (!lb)
        return -1;
    s->labels = lb;
    double *pts = realloc(s->points, sizeof *pts * 2 * (size_t)(s->n_points + add));
    if (!pts)
        return -1;
    s->points = pts;
    for (int k = 0; k < n_strokes; k++) {
        s->labels[s->n_strokes] = labels ? labels[k] : (sf_reading){.group = -1};
        s->stroke_n[s->n_strokes++] = strokes[k].n;
        memcpy(s->points + 2 * s->n_points, strokes[k].uv, sizeof(double) * 2 * (size_t)strokes[k].n);
        s->n_points += strokes[k].n;
    }
    return 0;
}

void sf_session_state_begin(sf_session_state *s, sf_rest rest)
{
    size_t nf = (size_t)s->n_fp3 / 3;
    if (rest == SF_REST_KEEP) {
        s->n_strokes = s->n_points = 0;
        memset(s->fixed_mask, 0, nf);
        memcpy(s->base_coeffs, s->coeffs, sizeof *s->coeffs * (size_t)s->n_coeffs);
    }
    memset(s->dragged_mask, 0, nf);
    memcpy(s->pinned, s->pins, nf);
    s->rest = rest;
}

int sf_session_state_same_keys(const sf_session_state *a, const sf_session_state *b)
{
    if (a->n_keys != b->n_keys)
        return 0;
    for (int k = 0; k < a->n_keys; k++)
        if (a->keys[k].id != b->keys[k].id || a->keys[k].time != b->keys[k].time ||
            memcmp(a->keys[k].fps, b->keys[k].fps, sizeof(double) * (size_t)a->n_fp3))
            return 0;
    return 1;
}

int sf_session_state_same_pose(const sf_session_state *a, const sf_session_state *b)
{
    size_t fp = sizeof(double) * (size_t)a->n_fp3, z = sizeof(double) * (size_t)a->n_coeffs;
    return a->n_strokes == b->n_strokes && a->n_points == b->n_points && a->rest == b->rest &&
           !memcmp(a->points, b->points, sizeof(double) * 2 * (size_t)a->n_points) &&
           !memcmp(a->fps, b->fps, fp) && !memcmp(a->origin, b->origin, fp) &&
           !memcmp(a->coeffs, b->coeffs, z) &&
           !memcmp(a->fixed_mask, b->fixed_mask, (size_t)a->n_fp3 / 3) &&
           !memcmp(a->dragged_mask, b->dragged_mask, (size_t)a->n_fp3 / 3);
}

int sf_session_state_take_keys(sf_session_state *dst, const sf_session_state *src)
{
    sf_session_state *c = sf_session_state_copy(src);
    if (!c)
        return -1;
    /* Swap the keyframes; ids stay unique: the next id is dst's, never lower. */
    sf_session_keyframe *keys = dst->keys;
    int n = dst->n_keys;
    dst->keys = c->keys, dst->n_keys = c->n_keys;
    c->keys = keys, c->n_keys = n;
    if (c->next_key_id > dst->next_key_id)
        dst->next_key_id = c->next_key_id;
    sf_session_state_free(c);
    return 0;
}

int sf_session_state_take_pose(sf_session_state *dst, const sf_session_state *src)
{
    sf_session_state *c = sf_session_state_copy(src);
    if (!c)
        return -1;
    /* c becomes the result: src's pose with dst's keyframes, pins and library. */
    sf_session_keyframe *keys = c->keys;
    int n_keys = c->n_keys;
    sf_session_pose *poses = c->poses;
    int n_poses = c->n_poses;
    unsigned char *pins = c->pins;
    c->keys = dst->keys, c->n_keys = dst->n_keys, c->next_key_id = dst->next_key_id;
    c->poses = dst->poses, c->n_poses = dst->n_poses;
    c->pins = dst->pins;
    dst->keys = keys, dst->n_keys = n_keys;
    dst->poses = poses, dst->n_poses = n_poses;
    dst->pins = pins;
    sf_session_state tmp = *dst;
    *dst = *c;
    *c = tmp;
    sf_session_state_free(c);
    return 0;
}

int sf_session_state_delete_stroke(sf_session_state *s, int k)
{
    if (k < 0 || k >= s->n_strokes)
        return -1;
    int at = 0;
    for (int i = 0; i < k; i++)
        at += s->stroke_n[i];
    int n = s->stroke_n[k];
    memmove(s->points + 2 * at, s->points + 2 * (at + n),
            sizeof *s->points * 2 * (size_t)(s->n_points - at - n));
    size_t after = (size_t)(s->n_strokes - k - 1);
    memmove(s->stroke_n + k, s->stroke_n + k + 1, sizeof *s->stroke_n * after);
    memmove(s->labels + k, s->labels + k + 1, sizeof *s->labels * after);
    s->n_points -= n;
    s->n_strokes--;
    return 0;
}

static int good_name(const char *name)
{
    size_t n = strlen(name);
    if (n == 0 || n >= SF_SESSION_NAME_LEN)
        return 0;
    for (size_t i = 0; i < n; i++)
        if ((unsigned char)name[i] < 0x20 || name[i] == 0x7f)
            return 0;
    return 1;
}

int sf_session_state_find_pose(const sf_session_state *s, const char *name)
{
    for (int k = 0; k < s->n_poses; k++)
        if (!strcmp(s->poses[k].name, name))
            return k;
    return -1;
}

int sf_session_state_save_pose(sf_session_state *s, const char *name, const char *by, double time)
{
    if (!good_name(name) || s->n_poses >= SF_SESSION_MAX_POSES ||
        sf_session_state_find_pose(s, name) >= 0)
        return -1;
    sf_session_pose *poses = realloc(s->poses, sizeof *poses * (size_t)(s->n_poses + 1));
    if (!poses)
        return -1;
    s->poses = poses;
    sf_session_pose p = {.time = time,
                         .fps = dup(s->fps, sizeof(double) * (size_t)s->n_fp3),
                         .origin = dup(s->origin, sizeof(double) * (size_t)s->n_fp3),
                         .coeffs = dup(s->coeffs, sizeof(double) * (size_t)s->n_coeffs)};
    if (!p.fps || !p.origin || !p.coeffs) {
        free(p.fps), free(p.origin), free(p.coeffs);
        return -1;
    }
    snprintf(p.name, sizeof p.name, "%s", name);
    snprintf(p.saved_by, sizeof p.saved_by, "%s", by ? by : "");
    s->poses[s->n_poses++] = p;
    return 0;
}

int sf_session_state_delete_pose(sf_session_state *s, const char *name)
{
    int k = sf_session_state_find_pose(s, name);
    if (k < 0)
        return -1;
    free(s->poses[k].fps), free(s->poses[k].origin), free(s->poses[k].coeffs);
    memmove(s->poses + k, s->poses + k + 1, sizeof *s->poses * (size_t)(s->n_poses - k - 1));
    s->n_poses--;
    return 0;
}

int sf_session_state_rename_pose(sf_session_state *s, const char *name, const char *to)
{
    int k = sf_session_state_find_pose(s, name);
    if (k < 0 || !good_name(to) || sf_session_state_find_pose(s, to) >= 0)
        return -1;
    snprintf(s->poses[k].name, sizeof s->poses[k].name, "%s", to);
    return 0;
}

void sf_session_state_apply_pose(sf_session_state *s, int k)
{
    sf_session_state_drop_drawn(s);
    sf_session_state_begin(s, SF_REST_KEEP);
    memcpy(s->origin, s->poses[k].origin, sizeof(double) * (size_t)s->n_fp3);
    memcpy(s->base_coeffs, s->poses[k].coeffs, sizeof(double) * (size_t)s->n_coeffs);
    memcpy(s->coeffs, s->poses[k].coeffs, sizeof(double) * (size_t)s->n_coeffs);
    memcpy(s->fps, s->poses[k].fps, sizeof(double) * (size_t)s->n_fp3);
}

int sf_session_state_keep_drawn(sf_session_state *s, const int *groups)
{
    int add = s->n_strokes;
    int keep = s->n_drawn + add > SF_MAX_STROKES ? SF_MAX_STROKES - add : s->n_drawn;
    if (add == 0)
        return 0;
    sf_drawn_stroke *d = malloc(sizeof *d * (size_t)(keep + add));
    if (!d)
        return -1;
    const double *uv = s->points;
    for (int k = 0; k < add; uv += 2 * s->stroke_n[k], k++) {
        sf_drawn_stroke *x = &d[keep + k];
        memcpy(x->right, s->view.right, sizeof x->right);
        memcpy(x->up, s->view.up, sizeof x->up);
        x->n = s->stroke_n[k];
        x->group = groups ? groups[k] : -1;
        if (!(x->uv = dup(uv, sizeof(double) * 2 * (size_t)x->n))) {
            while (k-- > 0)
                free(d[keep + k].uv);
            free(d);
            return -1;
        }
    }
    for (int k = 0; k < s->n_drawn - keep; k++) /* the oldest go */
        free(s->drawn[k].uv);
    memcpy(d, s->drawn + (s->n_drawn - keep), sizeof *d * (size_t)keep);
    free(s->drawn);
    s->drawn = d;
    s->n_drawn = keep + add;
    return 0;
}

void sf_session_state_drop_drawn(sf_session_state *s)
{
    for (int k = 0; k < s->n_drawn; k++)
        free(s->drawn[k].uv);
    s->n_drawn = 0;
}

int sf_session_state_copy_drawn(sf_session_state *dst, const sf_session_state *src)
{
    sf_drawn_stroke *d = calloc((size_t)src->n_drawn + 1, sizeof *d);
    if (!d)
        return -1;
    for (int k = 0; k < src->n_drawn; k++) {
        d[k] = src->drawn[k];
        if (!(d[k].uv = dup(src->drawn[k].uv, sizeof(double) * 2 * (size_t)d[k].n))) {
            while (k-- > 0)
                free(d[k].uv);
            free(d);
            return -1;
        }
    }
    sf_session_state_drop_drawn(dst);
    free(dst->drawn);
    dst->drawn = d;
    dst->n_drawn = src->n_drawn;
    return 0;
}

void sf_session_state_clear(sf_session_state *s, const double *neutral_fps)
{
    sf_session_state_drop_drawn(s);
    sf_session_state_begin(s, SF_REST_KEEP);
    memcpy(s->origin, neutral_fps, sizeof *s->origin * (size_t)s->n_fp3);
    memcpy(s->fps, neutral_fps, sizeof *s->fps * (size_t)s->n_fp3);
    memset(s->base_coeffs, 0, sizeof *s->base_coeffs * (size_t)s->n_coeffs);
    memset(s->coeffs, 0, sizeof *s->coeffs * (size_t)s->n_coeffs);
    s->component = -1;
}

void sf_session_state_request(const sf_session_state *s, sf_method method, sf_stroke *strokes,
                              sf_fixed_fp *fixed_buf, sf_dragged_fp *dragged_buf,
                              sf_pose_request *req)
{
    memset(req, 0, sizeof *req);
    req->view = s->view;
    req->method = method;
    int at = 0;
    for (int k = 0; k < s->n_strokes; k++) {
        strokes[k].n = s->stroke_n[k];
        strokes[k].uv = s->points + 2 * at;
        at += s->stroke_n[k];
    }
    req->n_strokes = s->n_strokes;
    req->strokes = strokes;
    for (int f = 0; f < s->n_fp3 / 3; f++)
        if (s->fixed_mask[f]) {
            fixed_buf[req->n_fixed].feature = f;
            memcpy(fixed_buf[req->n_fixed].xyz, s->fixed + 3 * f, sizeof(double) * 3);
            req->n_fixed++;
        }
    req->fixed = fixed_buf;
    for (int f = 0; f < s->n_fp3 / 3; f++)
        if (s->dragged_mask[f]) {
            dragged_buf[req->n_dragged].feature = f;
            memcpy(dragged_buf[req->n_dragged].uv, s->dragged_uv + 2 * f, sizeof(double) * 2);
            req->n_dragged++;
        }
    req->dragged = dragged_buf;
    req->rest = s->rest;
    req->labels = s->n_strokes ? s->labels : NULL;
    if (s->rest == SF_REST_KEEP) {
        req->base = s->origin;
        req->base_coeffs = s->base_coeffs;
        req->pinned = s->pinned;
    }
}

static int by_time(const void *a, const void *b)
{
    const sf_session_keyframe *x = a, *y = b;
    return (x->time > y->time) - (x->time < y->time);
}

static int find_key(const sf_session_state *s, int64_t id)
{
    for (int k = 0; k < s->n_keys; k++)
        if (s->keys[k].id == id)
            return k;
    return -1;
}

static int time_taken(const sf_session_state *s, double t, int64_t except)
{
    for (int k = 0; k < s->n_keys; k++)
        if (s->keys[k].id != except && fabs(s->keys[k].time - t) < 1e-6)
            return 1;
    return 0;
}

int sf_session_state_add_keyframe(sf_session_state *s, double time, int pose, int64_t *id)
{
    if (s->n_keys >= SF_SESSION_MAX_KEYFRAMES || time_taken(s, time, -1) || pose >= s->n_poses)
        return -1;
    const double *fps = pose < 0 ? s->fps : s->poses[pose].fps;
    const double *origin = pose < 0 ? s->origin : s->poses[pose].origin;
    const double *coeffs = pose < 0 ? s->coeffs : s->poses[pose].coeffs;
    sf_session_keyframe *keys = realloc(s->keys, sizeof *keys * (size_t)(s->n_keys + 1));
    if (!keys)
        return -1;
    s->keys = keys;
    sf_session_keyframe key = {
        .time = time,
        .fps = dup(fps, sizeof(double) * (size_t)s->n_fp3),
        .origin = dup(origin, sizeof(double) * (size_t)s->n_fp3),
        .coeffs = dup(coeffs, sizeof(double) * (size_t)s->n_coeffs)};
    if (!key.fps || !key.origin || !key.coeffs) {
        free(key.fps);
        free(key.origin);
        free(key.coeffs);
        return -1;
    }
    *id = key.id = s->next_key_id++;
    s->keys[s->n_keys++] = key;
    qsort(s->keys, (size_t)s->n_keys, sizeof *s->keys, by_time);
    return 0;
}

int sf_session_state_move_keyframe(sf_session_state *s, int64_t id, double time)
{
    int k = find_key(s, id);
    if (k < 0 || time_taken(s, time, id))
        return -1;
    s->keys[k].time = time;
    qsort(s->keys, (size_t)s->n_keys, sizeof *s->keys, by_time);
    return 0;
}

int sf_session_state_time_keyframe(sf_session_state *s, int64_t id, sf_key_timing timing)
{
    int k = find_key(s, id);
    if (k < 0 || timing.interp > SF_INTERP_HOLD || timing.ease > SF_EASE_IN_OUT)
        return -1;
    s->keys[k].timing = timing;
    return 0;
}

int sf_session_state_delete_keyframe(sf_session_state *s, int64_t id)
{
    int k = find_key(s, id);
    if (k < 0)
        return -1;
    free(s->keys[k].fps);
    free(s->keys[k].origin);
    free(s->keys[k].coeffs);
    memmove(s->keys + k, s->keys + k + 1, sizeof *s->keys * (size_t)(s->n_keys - k - 1));
    s->n_keys--;
    return 0;
}

/* ---- blob: little-endian, versioned ---- */

static void put_f64(sfp_buf *b, double v)
{
    uint64_t u;
    memcpy(&u, &v, 8);
    sfp_put_u32(b, (uint32_t)u);
    sfp_put_u32(b, (uint32_t)(u >> 32));
}

static void put_f64s(sfp_buf *b, const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        put_f64(b, v[i]);
}

void sf_session_state_encode(const sf_session_state *s, sfp_buf *b)
{
    sfp_put_u32(b, STATE_VERSION);
    sfp_put_u32(b, (uint32_t)s->n_fp3);
    put_f64s(b, s->view.right, 3);
    put_f64s(b, s->view.up, 3);
    sfp_put_u32(b, (uint32_t)s->n_strokes);
    for (int k = 0; k < s->n_strokes; k++)
        sfp_put_u32(b, (uint32_t)s->stroke_n[k]);
    put_f64s(b, s->points, 2 * (size_t)s->n_points);
    sfp_put_bytes(b, s->fixed_mask, (size_t)s->n_fp3 / 3);
    put_f64s(b, s->fixed, (size_t)s->n_fp3);
    put_f64s(b, s->fps, (size_t)s->n_fp3);
    sfp_put_u32(b, (uint32_t)(int32_t)s->component);
    sfp_put_u32(b, (uint32_t)s->n_keys);
    for (int k = 0; k < s->n_keys; k++) {
        put_f64(b, (double)s->keys[k].id);
        put_f64(b, s->keys[k].time);
        put_f64s(b, s->keys[k].fps, (size_t)s->n_fp3);
    }
    put_f64(b, (double)s->next_key_id);
    /* Version 2's section. */
    sfp_put_u32(b, (uint32_t)s->rest);
    sfp_put_u32(b, (uint32_t)s->n_coeffs);
    sfp_put_bytes(b, s->pinned, (size_t)s->n_fp3 / 3);
    for (int k = 0; k < s->n_strokes; k++) {
        sfp_put_u32(b, (uint32_t)(int32_t)s->labels[k].group);
        sfp_put_u32(b, (uint32_t)(int32_t)s->labels[k].first);
        sfp_put_u32(b, (uint32_t)(int32_t)s->labels[k].last);
    }
    put_f64s(b, s->base_coeffs, (size_t)s->n_coeffs);
    put_f64s(b, s->origin, (size_t)s->n_fp3);
    put_f64s(b, s->coeffs, (size_t)s->n_coeffs);
    for (int k = 0; k < s->n_keys; k++) {
        put_f64s(b, s->keys[k].origin, (size_t)s->n_fp3);
        put_f64s(b, s->keys[k].coeffs, (size_t)s->n_coeffs);
    }
    size_t nf = (size_t)s->n_fp3 / 3;
    sfp_put_bytes(b, s->pins, nf);
    sfp_put_bytes(b, s->dragged_mask, nf);
    for (size_t f = 0; f < nf; f++)
        if (s->dragged_mask[f])
            put_f64s(b, s->dragged_uv + 2 * f, 2);
    sfp_put_u32(b, (uint32_t)s->n_poses);
    for (int k = 0; k < s->n_poses; k++) {
        const sf_session_pose *p = &s->poses[k];
        for (int j = 0; j < 2; j++) {
            const char *t = j ? p->saved_by : p->name;
            sfp_put_u32(b, (uint32_t)strlen(t));
            sfp_put_bytes(b, t, strlen(t));
        }
        put_f64(b, p->time);
        put_f64s(b, p->fps, (size_t)s->n_fp3);
        put_f64s(b, p->origin, (size_t)s->n_fp3);
        put_f64s(b, p->coeffs, (size_t)s->n_coeffs);
    }
    for (int k = 0; k < s->n_keys; k++) {
        sfp_put_u8(b, s->keys[k].timing.interp);
        sfp_put_u8(b, s->keys[k].timing.ease);
    }
    sfp_put_u32(b, (uint32_t)s->n_drawn);
    for (int k = 0; k < s->n_drawn; k++) {
        const sf_drawn_stroke *d = &s->drawn[k];
        put_f64s(b, d->right, 3);
        put_f64s(b, d->up, 3);
        sfp_put_u32(b, (uint32_t)(int32_t)d->group);
        sfp_put_u32(b, (uint32_t)d->n);
        put_f64s(b, d->uv, 2 * (size_t)d->n);
    }
}

typedef struct reader {
    const unsigned char *p;
    size_t left;
    int bad;
} reader;

static uint32_t get_u32(reader *r)
{
    if (r->left < 4) {
        r->bad = 1;
        return 0;
    }
    uint32_t v = (uint32_t)r->p[0] | (uint32_t)r->p[1] << 8 | (uint32_t)r->p[2] << 16 |
                 (uint32_t)r->p[3] << 24;
    r->p += 4;
    r->left -= 4;
    return v;
}

static double get_f64(reader *r)
{
    uint64_t lo = get_u32(r), hi = get_u32(r);
    uint64_t u = lo | hi << 32;
    double v;
    memcpy(&v, &u, 8);
    if (!isfinite(v))
        r->bad = 1;
    return v;
}

static int get_f64s(reader *r, double *out, size_t n)
{
    if (r->left / 8 < n) {
        r->bad = 1;
        return -1;
    }
    for (size_t i = 0; i < n; i++)
        out[i] = get_f64(r);
    return r->bad ? -1 : 0;
}

/* An id stored as a double: a whole number int64_t holds, or refused (a
 * conversion of anything else is undefined). */
static int get_id(reader *r, int64_t *id)
{
    double v = get_f64(r);
    if (r->bad || !(v == floor(v) && fabs(v) < 0x1p63))
        return -1;
    *id = (int64_t)v;
    return 0;
}

/* n doubles into out, or skipped (out NULL). */
static int get_or_skip(reader *r, double *out, size_t n)
{
    if (out)
        return get_f64s(r, out, n);
    if (r->left / 8 < n)
        return r->bad = 1, -1;
    r->p += 8 * n;
    r->left -= 8 * n;
    return 0;
}

/* n bytes of 0 or 1. */
static int get_flags(reader *r, unsigned char *out, size_t n)
{
    if (r->left < n)
        return r->bad = 1, -1;
    for (size_t i = 0; i < n; i++)
        if ((out[i] = r->p[i]) > 1)
            return r->bad = 1, -1;
    r->p += n;
    r->left -= n;
    return 0;
}

/* Version 2's section (after next_key_id). A state of another number of
 * coefficients keeps its FPs as its origin and drops its keep edit. */
static int decode_v2(reader *r, sf_session_state *s, int n_coeffs)
{
    size_t nf = (size_t)s->n_fp3 / 3;
    uint32_t rest = get_u32(r), nz = get_u32(r);
    if (r->bad || (rest != SF_REST_KEEP && rest != SF_REST_INFER) || nz > (1u << 16))
        return -1;
    s->rest = (sf_rest)rest;
    if (get_flags(r, s->pinned, nf))
        return -1;
    for (int k = 0; k < s->n_strokes; k++) {
        s->labels[k].group = (int)(int32_t)get_u32(r);
        s->labels[k].first = (int)(int32_t)get_u32(r);
        s->labels[k].last = (int)(int32_t)get_u32(r);
    }
    int same = nz == (uint32_t)n_coeffs;
    if (get_or_skip(r, same ? s->base_coeffs : NULL, nz) ||
        get_f64s(r, s->origin, (size_t)s->n_fp3) ||
        get_or_skip(r, same ? s->coeffs : NULL, nz))
        return -1;
    for (int k = 0; k < s->n_keys; k++)
        if (get_f64s(r, s->keys[k].origin, (size_t)s->n_fp3) ||
            get_or_skip(r, same ? s->keys[k].coeffs : NULL, nz))
            return -1;
    if (get_flags(r, s->pins, nf) || get_flags(r, s->dragged_mask, nf))
        return -1;
    for (size_t f = 0; f < nf; f++)
        if (s->dragged_mask[f] && get_f64s(r, s->dragged_uv + 2 * f, 2))
            return -1;
    uint32_t np = get_u32(r);
    if (r->bad || np > SF_SESSION_MAX_POSES || r->left / 8 / (2 * (size_t)s->n_fp3 + 1) < np)
        return -1;
    free(s->poses);
    if (!(s->poses = calloc(np + 1, sizeof *s->poses)))
        return -1;
    for (uint32_t k = 0; k < np; k++) {
        sf_session_pose *p = &s->poses[k];
        s->n_poses = (int)k + 1;
        for (int j = 0; j < 2; j++) {
            char *t = j ? p->saved_by : p->name;
            uint32_t n = get_u32(r);
            if (r->bad || n >= SF_SESSION_NAME_LEN || r->left < n || memchr(r->p, 0, n))
                return -1;
            memcpy(t, r->p, n);
            t[n] = 0;
            r->p += n, r->left -= n;
        }
        if (!p->name[0] || sf_session_state_find_pose(s, p->name) != (int)k)
            return -1;
        p->time = get_f64(r);
        p->fps = malloc(sizeof(double) * (size_t)s->n_fp3);
        p->origin = malloc(sizeof(double) * (size_t)s->n_fp3);
        p->coeffs = calloc((size_t)n_coeffs + 1, sizeof(double));
        if (!p->fps || !p->origin || !p->coeffs || get_f64s(r, p->fps, (size_t)s->n_fp3) ||
            get_f64s(r, p->origin, (size_t)s->n_fp3) ||
            get_or_skip(r, same ? p->coeffs : NULL, nz))
            return -1;
        if (!same)
            memcpy(p->origin, p->fps, sizeof(double) * (size_t)s->n_fp3);
    }
    if (r->left / 2 < (size_t)s->n_keys)
        return r->bad = 1, -1;
    for (int k = 0; k < s->n_keys; k++) {
        sf_key_timing *t = &s->keys[k].timing;
        t->interp = r->p[0], t->ease = r->p[1];
        r->p += 2, r->left -= 2;
        if (t->interp > SF_INTERP_HOLD || t->ease > SF_EASE_IN_OUT)
            return r->bad = 1, -1;
    }
    uint32_t nd = get_u32(r);
    if (r->bad || nd > SF_MAX_STROKES || r->left / 64 < nd)
        return r->bad = 1, -1;
    free(s->drawn);
    if (!(s->drawn = calloc(nd + 1, sizeof *s->drawn)))
        return -1;
    for (uint32_t k = 0; k < nd; k++) {
        sf_drawn_stroke *d = &s->drawn[k];
        s->n_drawn = (int)k + 1;
        if (get_f64s(r, d->right, 3) || get_f64s(r, d->up, 3))
            return -1;
        d->group = (int)(int32_t)get_u32(r);
        uint32_t n = get_u32(r);
        if (r->bad || n > SF_STROKE_MAX_POINTS || r->left / 16 < n || d->group < -1)
            return r->bad = 1, -1;
        d->n = (int)n;
        if (!(d->uv = malloc(sizeof *d->uv * 2 * ((size_t)n + 1))) ||
            get_f64s(r, d->uv, 2 * (size_t)n))
            return -1;
    }
    if (!same) {
        memcpy(s->origin, s->fps, sizeof *s->origin * (size_t)s->n_fp3);
        for (int k = 0; k < s->n_keys; k++)
            memcpy(s->keys[k].origin, s->keys[k].fps, sizeof(double) * (size_t)s->n_fp3);
        if (s->rest == SF_REST_KEEP) { /* its edit can't be replayed: the pose as it was */
            s->n_strokes = s->n_points = 0;
            memset(s->fixed_mask, 0, nf);
            memset(s->dragged_mask, 0, nf);
        }
        memset(s->pinned, 0, nf);
    }
    return r->bad ? -1 : 0;
}

sf_session_state *sf_session_state_decode(const void *data, size_t len, int n_fp3, int n_coeffs)
{
    reader r = {.p = data, .left = len};
    uint32_t version = get_u32(&r);
    if ((version != 1 && version != STATE_VERSION) || get_u32(&r) != (uint32_t)n_fp3 ||
        n_coeffs < 0)
        return NULL;
    double neutral[3 * 256] = {0};
    if (n_fp3 > (int)(sizeof neutral / sizeof *neutral))
        return NULL;
    sf_session_state *s = sf_session_state_new(n_fp3 / 3, neutral, n_coeffs);
    if (!s)
        return NULL;
    double right[3], up[3];
    get_f64s(&r, right, 3);
    get_f64s(&r, up, 3);
    if (r.bad || sf_view_from_axes(right, up, &s->view, NULL) != SF_OK)
        goto bad;
    uint32_t ns = get_u32(&r);
    if (r.bad || ns > SF_MAX_STROKES || r.left / 4 < ns)
        goto bad;
    free(s->stroke_n);
    free(s->labels);
    s->labels = malloc(sizeof *s->labels * (ns + 1));
    if (!(s->stroke_n = malloc(sizeof *s->stroke_n * (ns + 1))) || !s->labels)
        goto bad;
    size_t total = 0;
    for (uint32_t k = 0; k < ns; k++) {
        s->stroke_n[k] = (int)get_u32(&r);
        s->labels[k] = (sf_reading){.group = -1};
        if (s->stroke_n[k] < 0 || s->stroke_n[k] > SF_STROKE_MAX_POINTS)
            goto bad;
        total += (size_t)s->stroke_n[k];
    }
    s->n_strokes = (int)ns;
    if (r.left / 16 < total)
        goto bad;
    free(s->points);
    if (!(s->points = malloc(sizeof *s->points * 2 * (total + 1))))
        goto bad;
    s->n_points = (int)total;
    if (get_f64s(&r, s->points, 2 * total) != 0 || r.left < (size_t)n_fp3 / 3)
        goto bad;
    memcpy(s->fixed_mask, r.p, (size_t)n_fp3 / 3);
    r.p += n_fp3 / 3;
    r.left -= (size_t)n_fp3 / 3;
    if (get_f64s(&r, s->fixed, (size_t)n_fp3) || get_f64s(&r, s->fps, (size_t)n_fp3))
        goto bad;
    s->component = (int)(int32_t)get_u32(&r);
    uint32_t nk = get_u32(&r);
    if (r.bad || nk > SF_SESSION_MAX_KEYFRAMES || r.left / 8 / (size_t)(n_fp3 + 2) < nk)
        goto bad;
    free(s->keys);
    if (!(s->keys = calloc(nk + 1, sizeof *s->keys)))
        goto bad;
    for (uint32_t k = 0; k < nk; k++) {
        if (get_id(&r, &s->keys[k].id))
            goto bad;
        s->keys[k].time = get_f64(&r);
        sf_session_keyframe *key = &s->keys[k];
        key->fps = malloc(sizeof(double) * (size_t)n_fp3);
        key->origin = malloc(sizeof(double) * (size_t)n_fp3);
        key->coeffs = calloc((size_t)n_coeffs + 1, sizeof(double));
        s->n_keys = (int)k + 1;
        if (!key->fps || !key->origin || !key->coeffs ||
            get_f64s(&r, key->fps, (size_t)n_fp3))
            goto bad;
        memcpy(key->origin, key->fps, sizeof(double) * (size_t)n_fp3); /* version 1 */
    }
    if (get_id(&r, &s->next_key_id) || r.bad)
        goto bad;
    if (version == 1) { /* an infer state: its FPs are its origin */
        s->rest = SF_REST_INFER;
        memcpy(s->origin, s->fps, sizeof *s->origin * (size_t)n_fp3);
    } else if (decode_v2(&r, s, n_coeffs) != 0) {
        goto bad;
    }
    if (r.left)
        goto bad;
    return s;
bad:
    sf_session_state_free(s);
    return NULL;
}
