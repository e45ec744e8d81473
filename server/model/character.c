#include "character.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "mesh_io.h"
#include "tsv.h"

/* Groups whose FPs form closed loops; every other group is an open chain. */
static int group_is_closed(const char *name)
{
    return strncmp(name, "eye", 3) == 0 || strncmp(name, "lip", 3) == 0;
}

static int parse_int(const char *s, long lo, long hi, int *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi)
        return 0;
    *out = (int)v;
    return 1;
}

static int copy_field(char *dst, size_t cap, const char *src)
{
    size_t n = strlen(src);
    if (n == 0 || n >= cap)
        return 0;
    memcpy(dst, src, n + 1);
    return 1;
}

static void path_join(char *out, size_t cap, const char *dir, const char *name)
{
    snprintf(out, cap, "%s/%s", dir, name);
}

/* Parse features.tsv; *lines_out gets each FP's line number (for messages
 * about it later), to be freed by the caller. */
static sf_code load_features(sf_character *c, const char *path,
                             int **lines_out, sf_error *err)
{
    int *lines = NULL;
    static const char *const header[] = {"id", "name", "group", "vertex",
                                         "sketchable", "boundary"};
    sf_tsv t;
    sf_code rc = sf_tsv_open(&t, path, err);
    if (rc != SF_OK)
        return rc;
    int r = sf_tsv_next(&t, err);
    if (r <= 0) {
        sf_tsv_close(&t);
        return r < 0 ? err->code : sf_fail(err, SF_ERR_FORMAT, "%s: empty file", path);
    }
    if ((rc = sf_tsv_expect_header(&t, header, 6, err)) != SF_OK)
        goto fail;
    int cap = 0;
    while ((r = sf_tsv_next(&t, err)) > 0) {
        if (t.n_fields != 6) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: expected 6 fields, found %d",
                         path, t.line, t.n_fields);
            goto fail;
        }
        if (c->n_features == cap) {
            cap = cap ? 2 * cap : 64;
            sf_feature *nf = realloc(c->features, sizeof *nf * cap);
            sf_feature_group *ng = realloc(c->groups, sizeof *ng * cap);
            int *nl = realloc(lines, sizeof *nl * cap);
            if (nf) c->features = nf;
            if (ng) c->groups = ng;
            if (nl) lines = nl;
            if (!nf || !ng || !nl) {
                rc = sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", path);
                goto fail;
            }
        }
        sf_feature *f = &c->features[c->n_features];
        memset(f, 0, sizeof *f);
        if (!copy_field(f->id, sizeof f->id, t.fields[0]) ||
            !copy_field(f->name, sizeof f->name, t.fields[1])) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: id and name must be 1-%d characters",
                         path, t.line, SF_ID_LEN - 1);
            goto fail;
        }
        if (!parse_int(t.fields[3], 0, INT_MAX, &f->vertex)) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: vertex '%s' is not a non-negative integer",
                         path, t.line, t.fields[3]);
            goto fail;
        }
        if (!parse_int(t.fields[4], 0, 1, &f->sketchable) ||
            !parse_int(t.fields[5], 0, 1, &f->boundary)) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: sketchable and boundary must be 0 or 1",
                         path, t.line);
            goto fail;
        }
        for (int i = 0; i < c->n_features; i++)
            if (strcmp(c->features[i].id, f->id) == 0) {
                rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: duplicate feature id '%s' (first on line %d)",
                             path, t.line, f->id, lines[i]);
                goto fail;
            }
        /* Rows of one group must be contiguous: their order is the path. */
        sf_feature_group *last = c->n_groups ? &c->groups[c->n_groups - 1] : NULL;
        if (!last || strcmp(last->name, t.fields[2]) != 0) {
            for (int g = 0; g < c->n_groups; g++)
                if (strcmp(c->groups[g].name, t.fields[2]) == 0) {
                    rc = sf_fail(err, SF_ERR_FORMAT,
                                 "%s:%d: rows of group '%s' must be contiguous (path order)",
                                 path, t.line, t.fields[2]);
                    goto fail;
                }
            last = &c->groups[c->n_groups++];
            memset(last, 0, sizeof *last);
            if (!copy_field(last->name, sizeof last->name, t.fields[2])) {
                rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: bad group name", path, t.line);
                goto fail;
            }
            last->first = c->n_features;
            last->closed = group_is_closed(last->name);
        }
        f->group = c->n_groups - 1;
        f->order = last->count++;
        last->sketchable += f->sketchable;
        lines[c->n_features++] = t.line;
    }
    if (r < 0) {
        rc = err->code;
        goto fail;
    }
    if (c->n_features == 0) {
        rc = sf_fail(err, SF_ERR_FORMAT, "%s: no feature points", path);
        goto fail;
    }
    /* A group is sketchable as a whole: a stroke follows all of its FPs. */
    for (int g = 0; g < c->n_groups; g++) {
        sf_feature_group *gr = &c->groups[g];
        if (gr->sketchable != 0 && gr->sketchable != gr->count) {
            rc = sf_fail(err, SF_ERR_FORMAT,
                         "%s:%d: group '%s' has %d sketchable FPs of %d; all or none must be",
                         path, lines[gr->first], gr->name, gr->sketchable, gr->count);
            goto fail;
        }
        if (gr->sketchable && gr->count < 2) {
            rc = sf_fail(err, SF_ERR_FORMAT,
                         "%s:%d: sketchable group '%s' needs at least 2 FPs",
                         path, lines[gr->first], gr->name);
            goto fail;
        }
        gr->sketchable = gr->sketchable > 0;
    }
    sf_tsv_close(&t);
    *lines_out = lines;
    return SF_OK;
fail:
    free(lines);
    sf_tsv_close(&t);
    return rc;
}

/* One face corner "v", "v/t", "v//n" or "v/t/n" at s: v a non-zero
 * integer naming a vertex defined above (negative: counted back from the
 * last). *end: just past the corner. */
static int corner_valid(const char *s, long n_vertices, const char **end)
{
    char *e;
    long v = strtol(s, &e, 10);
    int ok = e != s && (*e == '/' || *e == '\0' || isspace((unsigned char)*e));
    while (*e && !isspace((unsigned char)*e))
        e++;
    *end = e;
    return ok && (v > 0 ? v <= n_vertices : v < 0 && -v <= n_vertices);
}

/* Whether s (leading blanks skipped) starts with the keyword `key`. */
static int is_key(const char *s, char key)
{
    return s[0] == key && (s[1] == '\0' || isspace((unsigned char)s[1]));
}

static int has_obj_suffix(const char *path)
{
    size_t n = strlen(path);
    return n >= 4 && strcasecmp(path + n - 4, ".obj") == 0;
}

/* A face line (after its "f"): each corner a vertex among the `defined`
 * above, at least three corners. */
static sf_code check_face(const char *path, long lineno, const char *s, long defined,
                          sf_error *err)
{
    int corners = 0;
    for (;; corners++) {
        while (isspace((unsigned char)*s))
            s++;
        if (!*s)
            break;
        const char *start = s;
        if (!corner_valid(start, defined, &s)) {
            int len = s - start < 32 ? (int)(s - start) : 32;
            return sf_fail(err, SF_ERR_FORMAT, "%s:%ld: bad face corner \"%.*s\"", path,
                           lineno, len, start);
        }
    }
    if (corners < 3)
        return sf_fail(err, SF_ERR_FORMAT, "%s:%ld: a face needs 3 corners", path, lineno);
    return SF_OK;
}

/* A "v" record (after its "v "), vertex number n: three finite numbers. */
static sf_code check_vertex(const char *path, long lineno, const char *p, int n,
                            sf_error *err)
{
    for (int j = 0; j < 3; j++) {
        char *end;
        double x = strtod(p, &end);
        if (end == p)
            return sf_fail(err, SF_ERR_FORMAT, "%s:%ld: vertex %d needs 3 coordinates",
                           path, lineno, n);
        if (!isfinite(x))
            return sf_fail(err, SF_ERR_FORMAT, "%s:%ld: vertex %d has a non-finite coordinate",
                           path, lineno, n);
        p = end;
    }
    return SF_OK;
}

/* One pass over a pose's mesh file before OpenMesh reads it, so that a bad
 * line is an error naming its line:
 *  - every "v" record: three finite numbers (OpenMesh silently drops a
 *    record it cannot parse); *count gets the number of records;
 *  - in an .obj, every face line: each corner a vertex defined above, at
 *    least three. OpenMesh's OBJ reader (Debian builds it with assertions)
 *    aborts on a corner without a vertex index, e.g. "f /1 /2 /3", and
 *    warns and skips an out-of-range one: sf_mesh_read relies on this.
 * Faces may name any "v" keyword line, indented or not, as OpenMesh counts
 * them; a record is checked where "v" starts the line (an indented one is
 * still caught by load_pose_mesh's record count). A bad record is reported
 * before a bad face line wherever each is, as when these were two passes:
 * the first bad face line is kept while the records are checked on. */
static sf_code check_obj_lines(const char *path, int *count, sf_error *err)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return sf_fail(err, SF_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    int faces = has_obj_suffix(path), n = 0;
    char *line = NULL;
    size_t cap = 0;
    long lineno = 0, defined = 0; /* defined: "v" keyword lines so far */
    sf_code rc = SF_OK, face_rc = SF_OK;
    while (rc == SF_OK && getline(&line, &cap, f) >= 0) {
        lineno++;
        const char *s = line;
        while (isspace((unsigned char)*s))
            s++;
        if (faces && is_key(s, 'f')) {
            if (face_rc == SF_OK)
                face_rc = check_face(path, lineno, s + 1, defined, err);
            continue;
        }
        defined += is_key(s, 'v');
        if (line[0] == 'v' && (line[1] == ' ' || line[1] == '\t') &&
            (rc = check_vertex(path, lineno, line + 2, n, err)) == SF_OK)
            n++;
    }
    free(line);
    fclose(f);
    *count = n;
    return rc != SF_OK ? rc : face_rc;
}

static int same_connectivity(const sf_mesh *a, const sf_character *c)
{
    if (a->n_faces != c->n_faces)
        return 0;
    int corners = c->face_start[c->n_faces];
    return memcmp(a->face_start, c->face_start, sizeof(int) * (c->n_faces + 1)) == 0 &&
           memcmp(a->face_vertices, c->face_vertices, sizeof(int) * corners) == 0;
}

/* Read one pose's mesh into slot p, checking it against the neutral. */
static sf_code load_pose_mesh(sf_character *c, int p, const char *path,
                              const char *table, int table_line, sf_error *err)
{
    sf_mesh m;
    int records = 0;
    sf_code rc = check_obj_lines(path, &records, err);
    if (rc == SF_OK)
        rc = sf_mesh_read(path, &m, err);
    if (rc != SF_OK) {
        char why[sizeof err->message];
        memcpy(why, err->message, sizeof why);
        return sf_fail(err, rc, "%s:%d: %s", table, table_line, why);
    }
    if (m.n_vertices == 0 || m.n_faces == 0) {
        rc = sf_fail(err, SF_ERR_FORMAT, "%s: no vertices or faces", path);
    } else if (m.n_vertices != records) {
        rc = sf_fail(err, SF_ERR_FORMAT,
                     "%s: %d vertex records but the mesh reader kept %d", path,
                     records, m.n_vertices);
    } else if (p == 0) {
        c->n_vertices = m.n_vertices;
        c->n_faces = m.n_faces;
        c->face_start = m.face_start;
        c->face_vertices = m.face_vertices;
        m.face_start = m.face_vertices = NULL;
        c->poses = malloc(sizeof *c->poses * 3 * (size_t)c->n_vertices * c->n_poses);
        if (!c->poses)
            rc = sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", path);
    } else if (m.n_vertices != c->n_vertices) {
        rc = sf_fail(err, SF_ERR_FORMAT, "%s: %d vertices, the neutral (%s) has %d",
                     path, m.n_vertices, c->pose_names[0], c->n_vertices);
    } else if (!same_connectivity(&m, c)) {
        rc = sf_fail(err, SF_ERR_FORMAT,
                     "%s: face connectivity differs from the neutral (%s)", path,
                     c->pose_names[0]);
    }
    if (rc == SF_OK)
        memcpy(c->poses + 3 * (size_t)c->n_vertices * p, m.positions,
               sizeof *c->poses * 3 * (size_t)c->n_vertices);
    sf_mesh_free(&m);
    return rc;
}

typedef struct pose_row {
    int line;
    char file[1024];
} pose_row;

static sf_code load_poses(sf_character *c, const char *dir, const char *path,
                          sf_error *err)
{
    static const char *const header[] = {"index", "name", "file",
                                         "blendshape_weights"};
    sf_tsv t;
    pose_row *rows = NULL;
    sf_code rc = sf_tsv_open(&t, path, err);
    if (rc != SF_OK)
        return rc;
    int r = sf_tsv_next(&t, err), cap = 0;
    if (r <= 0) {
        rc = r < 0 ? err->code : sf_fail(err, SF_ERR_FORMAT, "%s: empty file", path);
        goto done;
    }
    /* The provenance column is optional. */
    if ((rc = sf_tsv_expect_header(&t, header, t.n_fields == 3 ? 3 : 4, err)) != SF_OK)
        goto done;
    int n_cols = t.n_fields;
    while ((r = sf_tsv_next(&t, err)) > 0) {
        int index;
        if (t.n_fields != n_cols) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: expected %d fields, found %d",
                         path, t.line, n_cols, t.n_fields);
            goto done;
        }
        if (!parse_int(t.fields[0], 0, INT_MAX, &index) || index != c->n_poses) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: index must be %d (rows in order from 0)",
                         path, t.line, c->n_poses);
            goto done;
        }
        if (c->n_poses == cap) {
            cap = cap ? 2 * cap : 64;
            pose_row *nr = realloc(rows, sizeof *nr * cap);
            char (*nn)[SF_NAME_LEN] = realloc(c->pose_names, sizeof *nn * cap);
            if (nr) rows = nr;
            if (nn) c->pose_names = nn;
            if (!nr || !nn) {
                rc = sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", path);
                goto done;
            }
        }
        if (!copy_field(c->pose_names[c->n_poses], SF_NAME_LEN, t.fields[1])) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: pose name must be 1-%d characters",
                         path, t.line, SF_NAME_LEN - 1);
            goto done;
        }
        for (int i = 0; i < c->n_poses; i++)
            if (strcmp(c->pose_names[i], t.fields[1]) == 0) {
                rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: duplicate pose name '%s'",
                             path, t.line, t.fields[1]);
                goto done;
            }
        rows[c->n_poses].line = t.line;
        if (!*t.fields[2] ||
            snprintf(rows[c->n_poses].file, sizeof rows->file, "%s/%s", dir,
                     t.fields[2]) >= (int)sizeof rows->file) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: bad file name", path, t.line);
            goto done;
        }
        c->n_poses++;
    }
    if (r < 0) {
        rc = err->code;
        goto done;
    }
    if (c->n_poses < 2) {
        rc = sf_fail(err, SF_ERR_FORMAT, "%s: need at least 2 poses, found %d",
                     path, c->n_poses);
        goto done;
    }
    for (int p = 0; p < c->n_poses && rc == SF_OK; p++)
        rc = load_pose_mesh(c, p, rows[p].file, path, rows[p].line, err);
done:
    free(rows);
    sf_tsv_close(&t);
    return rc;
}

/* ---- contours.tsv: the feature curves ---- */

__attribute__((format(printf, 3, 4)))
static int refuse(char *why, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, cap, fmt, ap);
    va_end(ap);
    return 0;
}

/* Where group g's FPs first lie along chain, each after the one before
 * (pos[0] = 0, the chain's start). Returns -1 if all are found, else the
 * order of the first FP that is not. */
static int fp_positions(const sf_character *c, int g, const int *chain, int n, int *pos)
{
    const sf_feature_group *gr = &c->groups[g];
    if (n < 1 || chain[0] != c->features[gr->first].vertex)
        return 0;
    if (pos)
        pos[0] = 0;
    for (int j = 1, k = 0; j < gr->count; j++) {
        int v = c->features[gr->first + j].vertex;
        for (k++; k < n && chain[k] != v; k++)
            ;
        if (k >= n)
            return j;
        if (pos)
            pos[j] = k;
    }
    return -1;
}

int sf_contour_valid(const sf_character *c, int g, const int *chain, int n, char *why,
                     size_t cap)
{
    if (!why)
        cap = 0;
    if (g < 0 || g >= c->n_groups)
        return refuse(why, cap, "no group %d", g);
    const sf_feature_group *gr = &c->groups[g];
    if (!gr->sketchable)
        return refuse(why, cap, "group '%s' is not sketchable: only sketchable groups have contours",
                      gr->name);
    if (n < 2)
        return refuse(why, cap, "the contour of group '%s' has %d vertices; it needs at least 2",
                      gr->name, n);
    for (int i = 0; i < n; i++)
        if (chain[i] < 0 || chain[i] >= c->n_vertices)
            return refuse(why, cap,
                          "contour vertex %d of group '%s' is out of range (mesh has %d vertices)",
                          chain[i], gr->name, c->n_vertices);
    for (int i = 1; i < n; i++)
        if (chain[i] == chain[i - 1])
            return refuse(why, cap,
                          "the contour of group '%s' repeats vertex %d (at %d and %d in the chain)",
                          gr->name, chain[i], i - 1, i);
    if (gr->closed && chain[n - 1] == chain[0])
        return refuse(why, cap,
                      "the contour of closed group '%s' ends at its first vertex %d "
                      "(the last vertex joins the first; do not repeat it)",
                      gr->name, chain[0]);
    const sf_feature *first = &c->features[gr->first];
    if (chain[0] != first->vertex)
        return refuse(why, cap,
                      "the contour of group '%s' starts at vertex %d, not at its first FP's "
                      "(%s, vertex %d)",
                      gr->name, chain[0], first->id, first->vertex);
    int missing = fp_positions(c, g, chain, n, NULL);
    if (missing >= 0) {
        const sf_feature *f = &c->features[gr->first + missing], *prev = f - 1;
        return refuse(why, cap,
                      "the contour of group '%s' does not pass FP %s (vertex %d) after FP %s "
                      "(vertex %d): it must run through the group's FPs in row order",
                      gr->name, f->id, f->vertex, prev->id, prev->vertex);
    }
    return 1;
}

int sf_contour_fp_positions(const sf_character *c, int g, int *pos)
{
    const sf_feature_group *gr = &c->groups[g];
    return gr->contour && gr->contour_n >= 2 &&
           fp_positions(c, g, gr->contour, gr->contour_n, pos) < 0;
}

/* The vertices field: space-separated non-negative integers. *chain (caller
 * frees) gets them; on a bad token, *bad points at it. */
static sf_code parse_chain(char *s, int **chain, int *n, const char **bad)
{
    int count = 0;
    for (const char *p = s; *p;) {
        while (*p == ' ')
            p++;
        if (!*p)
            break;
        count++;
        while (*p && *p != ' ')
            p++;
    }
    *chain = malloc(sizeof **chain * (size_t)(count ? count : 1));
    *n = 0;
    *bad = NULL;
    if (!*chain)
        return SF_ERR_NOMEM;
    for (char *p = s; *p;) {
        while (*p == ' ')
            p++;
        if (!*p)
            break;
        char *tok = p;
        while (*p && *p != ' ')
            p++;
        char keep = *p;
        *p = '\0';
        int ok = parse_int(tok, 0, INT_MAX, &(*chain)[*n]);
        if (!ok) {
            *bad = tok;
            return SF_ERR_FORMAT; /* tok stays terminated, for the message */
        }
        *p = keep;
        ++*n;
    }
    return SF_OK;
}

/* Parse the optional contours.tsv into the groups' contours; run after the
 * features and the meshes are loaded (chains are checked against both). */
static sf_code load_contours(sf_character *c, const char *path, sf_error *err)
{
    static const char *const header[] = {"group", "closed", "vertices"};
    struct stat st;
    if (stat(path, &st) != 0 && errno == ENOENT)
        return SF_OK; /* no contours: strokes follow the FP polylines */
    sf_tsv t;
    sf_code rc = sf_tsv_open(&t, path, err);
    if (rc != SF_OK)
        return rc;
    int *listed = calloc((size_t)c->n_groups, sizeof *listed); /* line of each group's row */
    int *chain = NULL;
    if (!listed) {
        rc = sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", path);
        goto done;
    }
    int r = sf_tsv_next(&t, err);
    if (r <= 0) {
        rc = r < 0 ? err->code : sf_fail(err, SF_ERR_FORMAT, "%s: empty file", path);
        goto done;
    }
    if ((rc = sf_tsv_expect_header(&t, header, 3, err)) != SF_OK)
        goto done;
    while ((r = sf_tsv_next(&t, err)) > 0) {
        if (t.n_fields != 3) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: expected 3 fields, found %d", path,
                         t.line, t.n_fields);
            goto done;
        }
        int g = 0, closed, n;
        while (g < c->n_groups && strcmp(c->groups[g].name, t.fields[0]) != 0)
            g++;
        if (g == c->n_groups) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: unknown group '%.64s' (not in features.tsv)",
                         path, t.line, t.fields[0]);
            goto done;
        }
        sf_feature_group *gr = &c->groups[g];
        if (!gr->sketchable) {
            rc = sf_fail(err, SF_ERR_FORMAT,
                         "%s:%d: group '%s' is not sketchable: only sketchable groups have contours",
                         path, t.line, gr->name);
            goto done;
        }
        if (listed[g]) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: group '%s' listed twice (first on line %d)",
                         path, t.line, gr->name, listed[g]);
            goto done;
        }
        listed[g] = t.line;
        if (!parse_int(t.fields[1], 0, 1, &closed)) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: closed must be 0 or 1", path, t.line);
            goto done;
        }
        if (closed != gr->closed) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: closed is %d but group '%s' is %s", path,
                         t.line, closed, gr->name,
                         gr->closed ? "a closed loop (eyes, lips)" : "an open chain");
            goto done;
        }
        const char *bad;
        if ((rc = parse_chain(t.fields[2], &chain, &n, &bad)) != SF_OK) {
            if (rc == SF_ERR_NOMEM)
                rc = sf_fail(err, rc, "%s: out of memory", path);
            else
                rc = sf_fail(err, rc, "%s:%d: contour vertex '%.32s' is not a non-negative integer",
                             path, t.line, bad);
            goto done;
        }
        char why[256];
        if (!sf_contour_valid(c, g, chain, n, why, sizeof why)) {
            rc = sf_fail(err, SF_ERR_FORMAT, "%s:%d: %s", path, t.line, why);
            goto done;
        }
        gr->contour = chain;
        gr->contour_n = n;
        chain = NULL;
    }
    if (r < 0)
        rc = err->code;
done:
    free(chain);
    free(listed);
    sf_tsv_close(&t);
    return rc;
}

static sf_code check_feature_vertices(const sf_character *c, const char *path, const int *lines,
                                      sf_error *err)
{
    for (int i = 0; i < c->n_features; i++)
        if (c->features[i].vertex >= c->n_vertices)
            return sf_fail(err, SF_ERR_FORMAT,
                           "%s:%d: feature '%s' vertex %d is out of range (mesh has %d vertices)",
                           path, lines[i], c->features[i].id, c->features[i].vertex,
                           c->n_vertices);
    return SF_OK;
}

sf_code sf_character_load(const char *dir, sf_character *c, sf_error *err)
{
    sf_error local;
    if (!err)
        err = &local; /* the loaders below read back err->code */
    memset(c, 0, sizeof *c);
    char path[1024];
    int *lines = NULL;
    size_t n = strlen(dir);
    while (n > 1 && dir[n - 1] == '/')
        n--;
    const char *base = dir + n;
    while (base > dir && base[-1] != '/')
        base--;
    snprintf(c->name, sizeof c->name, "%.*s", (int)(dir + n - base), base);

    path_join(path, sizeof path, dir, "features.tsv");
    sf_code rc = load_features(c, path, &lines, err);
    if (rc == SF_OK) {
        char poses_path[1024];
        path_join(poses_path, sizeof poses_path, dir, "poses.tsv");
        rc = load_poses(c, dir, poses_path, err);
    }
    if (rc == SF_OK)
        rc = check_feature_vertices(c, path, lines, err);
    free(lines);
    char contours[1024];
    path_join(contours, sizeof contours, dir, "contours.tsv");
    if (rc == SF_OK)
        rc = load_contours(c, contours, err);
    if (rc != SF_OK)
        sf_character_free(c);
    return rc;
}

sf_code sf_character_add_features(sf_character *c, const char *features_path,
                                  const char *contours_path, sf_error *err)
{
    sf_error local;
    if (!err)
        err = &local;
    int *lines = NULL;
    sf_code rc = load_features(c, features_path, &lines, err);
    if (rc == SF_OK)
        rc = check_feature_vertices(c, features_path, lines, err);
    free(lines);
    if (rc == SF_OK && contours_path)
        rc = load_contours(c, contours_path, err);
    return rc;
}

void sf_character_free(sf_character *c)
{
    free(c->poses);
    free(c->pose_names);
    free(c->face_start);
    free(c->face_vertices);
    free(c->uvs);
    free(c->target_range);
    free(c->features);
    for (int g = 0; c->groups && g < c->n_groups; g++)
        free(c->groups[g].contour);
    free(c->groups);
    memset(c, 0, sizeof *c);
}

void sf_character_clear_features(sf_character *c)
{
    free(c->features);
    for (int g = 0; c->groups && g < c->n_groups; g++)
        free(c->groups[g].contour);
    free(c->groups);
    c->features = NULL, c->groups = NULL, c->n_features = c->n_groups = 0;
}

void sf_character_vertex_normals(const sf_character *c, const double *v, double *n)
{
    memset(n, 0, sizeof *n * 3 * (size_t)c->n_vertices);
    for (int f = 0; f < c->n_faces; f++) {
        const int *fv = c->face_vertices + c->face_start[f];
        int deg = c->face_start[f + 1] - c->face_start[f];
        for (int k = 1; k + 1 < deg; k++) {
            const double *a = v + 3 * fv[0], *b = v + 3 * fv[k], *d = v + 3 * fv[k + 1];
            double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
            double e2[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
            double x[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                           e1[0] * e2[1] - e1[1] * e2[0]};
            for (int j = 0; j < 3; j++)
                for (int i = 0; i < 3; i++)
                    n[3 * (size_t)(j == 0 ? fv[0] : j == 1 ? fv[k] : fv[k + 1]) + i] += x[i];
        }
    }
    for (int i = 0; i < c->n_vertices; i++) {
        double *a = n + 3 * (size_t)i, len = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        for (int j = 0; j < 3; j++)
            a[j] = len > 0 ? a[j] / len : 0.0;
    }
}

double *sf_character_feature_matrix(const sf_character *c)
{
    int cols = 3 * c->n_features;
    double *P = malloc(sizeof *P * (size_t)c->n_poses * cols);
    if (!P)
        return NULL;
    for (int p = 0; p < c->n_poses; p++)
        for (int f = 0; f < c->n_features; f++)
            for (int j = 0; j < 3; j++)
                P[(size_t)p * cols + 3 * f + j] =
                    c->poses[((size_t)p * c->n_vertices + c->features[f].vertex) * 3 + j];
    return P;
}

int sf_character_sketchable_count(const sf_character *c)
{
    int n = 0;
    for (int i = 0; i < c->n_features; i++)
        n += c->features[i].sketchable;
    return n;
}

static void *dup_bytes(const void *src, size_t n)
{
    void *p = malloc(n ? n : 1);
    if (p && n)
        memcpy(p, src, n);
    return p;
}

/* dst's own copies of src's FP tables (features, groups and their
 * contours); 1, or 0 out of memory with dst's tables left NULL or partly
 * copied (freed with dst as ever). */
static int copy_feature_tables(const sf_character *src, sf_character *dst)
{
    dst->n_features = src->n_features;
    dst->n_groups = src->n_groups;
    dst->features = dup_bytes(src->features, sizeof *src->features * src->n_features);
    dst->groups = dup_bytes(src->groups, sizeof *src->groups * src->n_groups);
    int ok = dst->features && dst->groups;
    /* The contours are the source's until copied: none is freed with dst. */
    for (int g = 0; dst->groups && g < dst->n_groups; g++)
        dst->groups[g].contour = NULL;
    for (int g = 0; ok && g < dst->n_groups; g++)
        if (src->groups[g].contour) {
            sf_feature_group *gr = &dst->groups[g];
            ok = (gr->contour = dup_bytes(src->groups[g].contour,
                                          sizeof(int) * (size_t)src->groups[g].contour_n)) != NULL;
        }
    return ok;
}

sf_code sf_character_copy_topology(const sf_character *src, sf_character *dst,
                                   sf_error *err)
{
    *dst = *src;
    dst->poses = NULL;
    dst->features = NULL;
    dst->groups = NULL;
    dst->pose_names = dup_bytes(src->pose_names, sizeof *src->pose_names * src->n_poses);
    dst->face_start = dup_bytes(src->face_start, sizeof(int) * (src->n_faces + 1));
    dst->face_vertices = dup_bytes(src->face_vertices,
                                   sizeof(int) * src->face_start[src->n_faces]);
    dst->uvs = src->uvs ? dup_bytes(src->uvs, sizeof(float) * 2 * (size_t)src->n_vertices) : NULL;
    dst->target_range = src->target_range
                            ? dup_bytes(src->target_range, sizeof(double) * 2 * (size_t)src->n_poses)
                            : NULL;
    int ok = copy_feature_tables(src, dst) && dst->pose_names && dst->face_start &&
             dst->face_vertices && (dst->uvs || !src->uvs) &&
             (dst->target_range || !src->target_range);
    if (!ok) {
        sf_character_free(dst);
        return sf_fail(err, SF_ERR_NOMEM, "character: out of memory");
    }
    return SF_OK;
}

int sf_character_same_topology(const sf_character *a, const sf_character *b)
{
    if (a->n_vertices != b->n_vertices || a->n_faces != b->n_faces ||
        a->face_start[a->n_faces] != b->face_start[b->n_faces])
        return 0;
    return !memcmp(a->face_start, b->face_start, sizeof(int) * (size_t)(a->n_faces + 1)) &&
           !memcmp(a->face_vertices, b->face_vertices,
                   sizeof(int) * (size_t)a->face_start[a->n_faces]);
}

sf_code sf_character_copy_features(const sf_character *src, sf_character *dst, sf_error *err)
{
    if (!sf_character_same_topology(src, dst))
        return sf_fail(err, SF_ERR_INVALID, "%s and %s differ in topology: no FPs to transfer",
                       src->name, dst->name);
    if (dst->features || dst->groups)
        return sf_fail(err, SF_ERR_INVALID, "%s has its feature points already", dst->name);
    if (!copy_feature_tables(src, dst)) {
        sf_character_clear_features(dst);
        return sf_fail(err, SF_ERR_NOMEM, "character: out of memory");
    }
    return SF_OK;
}
