/* The character table: one library-owned form (NUL-terminated strings in an
 * arena) built from either the binary SFP_CHARACTERS reply or the HTTP JSON. */
#include <jansson.h>
#include <string.h>

#include "sfc_internal.h"

void sfc_characters_free(sfc_characters *list)
{
    if (!list)
        return;
    sfc_arena_free(list->storage_);
    memset(list, 0, sizeof *list);
}

const sfc_character *sfc_find_character(const sfc_characters *list, const char *id)
{
    for (int i = 0; list && id && i < list->n; i++)
        if (strcmp(list->characters[i].id, id) == 0)
            return &list->characters[i];
    return NULL;
}

int sfc_feature_index(const sfc_character *ch, const char *fp_id)
{
    for (int i = 0; ch && fp_id && i < ch->n_features; i++)
        if (strcmp(ch->features[i].id, fp_id) == 0)
            return i;
    return -1;
}

static char *dup_str(sfc_arena **a, sfp_str s)
{
    return sfc_arena_strndup(a, s.s ? s.s : "", s.s ? s.len : 0);
}

sfc_code sfc_characters_from_proto(const sfp_characters *in, sfc_characters *out,
                                   sfc_error *err)
{
    memset(out, 0, sizeof *out);
    sfc_arena *a = NULL;
    sfc_character *chars = sfc_arena_alloc(&a, sizeof *chars * (in->n + 1u));
    if (!chars)
        goto nomem;
    for (int i = 0; i < in->n; i++) {
        const sfp_character *pc = &in->characters[i];
        sfc_character *c = &chars[i];
        sfc_feature *fs = sfc_arena_alloc(&a, sizeof *fs * (pc->n_features + 1u));
        const char **poses = sfc_arena_alloc(&a, sizeof *poses * (pc->n_poses + 1u));
        if (!fs || !poses || !(c->id = dup_str(&a, pc->id)))
            goto nomem;
        c->n_vertices = pc->n_vertices;
        c->n_faces = pc->n_faces;
        for (int f = 0; f < pc->n_features; f++) {
            const sfp_feature *pf = &pc->features[f];
            if (!(fs[f].id = dup_str(&a, pf->id)) || !(fs[f].name = dup_str(&a, pf->name)) ||
                !(fs[f].group = dup_str(&a, pf->group)))
                goto nomem;
            fs[f].sketchable = (pf->flags & SFP_FP_SKETCHABLE) != 0;
            fs[f].boundary = (pf->flags & SFP_FP_BOUNDARY) != 0;
        }
        for (int p = 0; p < pc->n_poses; p++)
            if (!(poses[p] = dup_str(&a, pc->poses[p])))
                goto nomem;
        c->n_features = pc->n_features;
        c->features = fs;
        c->n_poses = pc->n_poses;
        c->poses = poses;
    }
    out->n = in->n;
    out->characters = chars;
    out->storage_ = a;
    return SFC_OK;
nomem:
    sfc_arena_free(a);
    return sfc_fail(err, SFC_ERR_NOMEM, "out of memory for the character table");
}

/* A string member (required or "" when absent). */
static const char *member_str(const json_t *o, const char *key, int required, int *bad)
{
    const json_t *v = json_object_get(o, key);
    if (!v) {
        if (required)
            *bad = 1;
        return "";
    }
    if (!json_is_string(v)) {
        *bad = 1;
        return "";
    }
    return json_string_value(v);
}

sfc_code sfc_characters_from_json(const char *text, size_t len, sfc_characters *out,
                                  sfc_error *err)
{
    memset(out, 0, sizeof *out);
    json_error_t je;
    json_t *root = json_loadb(text, len, 0, &je);
    if (!root)
        return sfc_fail(err, SFC_ERR_PROTOCOL, "character list: bad JSON at line %d: %s",
                        je.line, je.text);
    sfc_arena *a = NULL;
    sfc_code rc = SFC_OK;
    const json_t *arr = json_object_get(root, "characters");
    if (!json_is_array(arr) || json_array_size(arr) > 65535) {
        rc = sfc_fail(err, SFC_ERR_PROTOCOL, "character list: no \"characters\" array");
        goto done;
    }
    size_t n = json_array_size(arr);
    sfc_character *chars = sfc_arena_alloc(&a, sizeof *chars * (n + 1));
    if (!chars)
        goto nomem;
    for (size_t i = 0; i < n; i++) {
        const json_t *jc = json_array_get(arr, i);
        sfc_character *c = &chars[i];
        int bad = !json_is_object(jc);
        const char *id = member_str(jc, "id", 1, &bad);
        const json_t *jv = json_object_get(jc, "vertices"), *jf = json_object_get(jc, "faces");
        const json_t *jfps = json_object_get(jc, "feature_points");
        const json_t *jposes = json_object_get(jc, "poses");
        if (bad || (jv && !json_is_integer(jv)) || (jf && !json_is_integer(jf)) ||
            (jfps && !json_is_array(jfps)) || (jposes && !json_is_array(jposes)) ||
            json_array_size(jfps) > 65535 || json_array_size(jposes) > 65535) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "character list: entry %zu is malformed", i);
            goto done;
        }
        json_int_t nv = jv ? json_integer_value(jv) : 0, nf = jf ? json_integer_value(jf) : 0;
        if (nv < 0 || nv > UINT32_MAX || nf < 0 || nf > UINT32_MAX) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "character list: entry %zu: bad counts", i);
            goto done;
        }
        c->n_vertices = (uint32_t)nv;
        c->n_faces = (uint32_t)nf;
        size_t nfp = json_array_size(jfps), np = json_array_size(jposes);
        sfc_feature *fs = sfc_arena_alloc(&a, sizeof *fs * (nfp + 1));
        const char **poses = sfc_arena_alloc(&a, sizeof *poses * (np + 1));
        if (!fs || !poses || !(c->id = sfc_arena_strndup(&a, id, strlen(id))))
            goto nomem;
        for (size_t f = 0; f < nfp; f++) {
            const json_t *jfp = json_array_get(jfps, f);
            int fbad = !json_is_object(jfp);
            const char *fid = member_str(jfp, "id", 1, &fbad);
            const char *name = member_str(jfp, "name", 0, &fbad);
            const char *group = member_str(jfp, "group", 0, &fbad);
            const json_t *sk = json_object_get(jfp, "sketchable");
            const json_t *bd = json_object_get(jfp, "boundary");
            if (fbad || (sk && !json_is_boolean(sk)) || (bd && !json_is_boolean(bd))) {
                rc = sfc_fail(err, SFC_ERR_PROTOCOL,
                              "character list: %s: feature point %zu is malformed", c->id, f);
                goto done;
            }
            if (!(fs[f].id = sfc_arena_strndup(&a, fid, strlen(fid))) ||
                !(fs[f].name = sfc_arena_strndup(&a, name, strlen(name))) ||
                !(fs[f].group = sfc_arena_strndup(&a, group, strlen(group))))
                goto nomem;
            fs[f].sketchable = json_is_true(sk);
            fs[f].boundary = json_is_true(bd);
        }
        for (size_t p = 0; p < np; p++) {
            const char *s = json_string_value(json_array_get(jposes, p));
            if (!s) {
                rc = sfc_fail(err, SFC_ERR_PROTOCOL, "character list: %s: pose %zu is not a string",
                              c->id, p);
                goto done;
            }
            if (!(poses[p] = sfc_arena_strndup(&a, s, strlen(s))))
                goto nomem;
        }
        c->n_features = (int)nfp;
        c->features = fs;
        c->n_poses = (int)np;
        c->poses = poses;
    }
    out->n = (int)n;
    out->characters = chars;
    out->storage_ = a;
    a = NULL;
    goto done;
nomem:
    rc = sfc_fail(err, SFC_ERR_NOMEM, "out of memory for the character table");
done:
    sfc_arena_free(a);
    json_decref(root);
    return rc;
}
