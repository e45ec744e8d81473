/* GET /v1/characters[/{id}[/mesh]]. */
#include "api.h"

#include <jansson.h>
#include <stdio.h>
#include <string.h>

#include "http_negotiate.h"
#include "http_request.h"
#include "media_types.h"
#include "mesh_formats.h"
#include "pose_frames.h"
#include "server.h"
#include "sessions.h"

int sf_api_mesh_stream(sf_conn *c, sf_http_request *r, int is_draco, int weights_ok)
{
    char v[16];
    int found = sf_http_query_param(r, "mesh", v, sizeof v);
    if (found == 0 || (found > 0 && strcmp(v, "full") == 0))
        return 0;
    if (found > 0 && weights_ok && strcmp(v, "weights") == 0)
        return 2;
    if (found < 0 || strcmp(v, "stream") != 0) {
        sf_http_respond_error(c, r, 400, "bad query",
                              weights_ok ? "mesh= takes full, stream or weights"
                                         : "mesh= takes full or stream");
        return -1;
    }
    if (!is_draco) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "mesh=stream replies are application/x-draco (a point cloud)");
        return -1;
    }
    return 1;
}

int sf_api_gltf_plain(sf_conn *c, sf_http_request *r, int is_glb)
{
    char v[16];
    int found = sf_http_query_param(r, "gltf", v, sizeof v);
    if (found == 0 || (found > 0 && strcmp(v, "plain") == 0))
        return is_glb;
    if (found > 0 && strcmp(v, "draco") == 0)
        return 0;
    sf_http_respond_error(c, r, 400, "bad query", "gltf= takes plain or draco");
    return -1;
}

/* s percent-encoded as one path segment (unreserved bytes as they are). */
static void path_segment(const char *s, char *out, size_t cap)
{
    size_t n = 0;
    for (; *s && n + 4 < cap; s++) {
        unsigned char ch = (unsigned char)*s;
        if ((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
            strchr("-._~", ch))
            out[n++] = (char)ch;
        else
            n += (size_t)snprintf(out + n, cap - n, "%%%02X", ch);
    }
    out[n] = 0;
}

json_t *sf_api_character_json(const sf_entry *e)
{
    const sf_character *c = &e->model.character;
    json_t *fps = json_array(), *poses = json_array();
    for (int f = 0; f < c->n_features; f++) {
        const sf_feature *ft = &c->features[f];
        json_array_append_new(fps, json_pack("{s:s, s:s, s:s, s:b, s:b}", "id", ft->id, "name",
                                             ft->name, "group", c->groups[ft->group].name,
                                             "sketchable", ft->sketchable, "boundary",
                                             ft->boundary));
    }
    for (int p = 0; p < c->n_poses; p++)
        json_array_append_new(poses, json_string(c->pose_names[p]));
    /* The range of each example pose's weight on the rig (?weights=rig). */
    json_t *ranges = json_object();
    const double *range = sf_character_example_ranges(c);
    for (int p = 1; p < c->n_poses; p++)
        json_object_set_new(ranges, c->pose_names[p],
                            json_pack("[f, f]", range ? range[2 * (p - 1)] : 0.0,
                                      range ? range[2 * (p - 1) + 1] : 1.0));
    /* The regions a keep edit moves one at a time, and "pins" names. */
    const sf_regions *rs = &e->model.regions;
    json_t *regions = json_array();
    for (int k = 0; k < rs->n; k++) {
        json_t *ids = json_array();
        for (int i = 0; i < rs->r[k].n_fps; i++)
            json_array_append_new(ids, json_string(c->features[rs->r[k].fps[i]].id));
        json_array_append_new(regions, json_pack("{s:s, s:o}", "name", rs->r[k].name,
                                                 "feature_points", ids));
    }
    /* The morph basis weights replies refer to (?mesh=weights). */
    const sf_morph_basis *b = &e->model.morph;
    char tag[16], url[160];
    snprintf(tag, sizeof tag, "%08x", (unsigned)b->tag);
    char id[96];
    path_segment(e->id, id, sizeof id);
    snprintf(url, sizeof url, "/v1/characters/%s/basis.glb?basis=%s", id, tag);
    return json_pack("{s:s, s:s, s:b, s:i, s:i, s:o, s:o, s:o, s:o, s:{s:s, s:i, s:s}}", "id",
                     e->id, "status", "ready", "uploaded", e->uploaded, "vertices", c->n_vertices,
                     "faces", c->n_faces, "feature_points", fps, "poses", poses, "rig_ranges",
                     ranges, "regions", regions, "basis", "tag", tag, "targets", b->n_targets,
                     "url", url);
}

void sf_api_characters(sf_conn *c, sf_http_request *r)
{
    const sf_registry *reg = c->srv->registry;
    json_t *list = json_array();
    for (int i = 0; i < reg->n; i++)
        json_array_append_new(list, sf_api_character_json(reg->entries[i]));
    /* Those not served: failed, and uploads on their way (importing, training,
     * needs_features). */
    json_t *failed = json_array(), *pending = json_array();
    for (int i = 0; i < reg->n_status; i++)
        json_array_append_new(atomic_load(&reg->status[i]->state) == SF_CHARACTER_FAILED ? failed
                                                                                        : pending,
                              sf_api_status_json(reg->status[i]));
    sf_http_respond_json(c, r, 200, json_pack("{s:o, s:o, s:o}", "characters", list, "failed",
                                              failed, "pending", pending));
}

/* In sf_mesh_format's order (the index negotiated is the format). */
static const char *const mesh_offers[] = {SF_MEDIA_DRACO, SF_MEDIA_RAW, SF_MEDIA_OBJ, SF_MEDIA_GLB};

void sf_api_mesh(sf_conn *c, sf_http_request *r, const sf_entry *e)
{
    char pose_name[128];
    int found = sf_http_query_param(r, "pose", pose_name, sizeof pose_name);
    if (found < 0) {
        sf_http_respond_error(c, r, 400, "bad query", "pose=NAME must be URL-encoded");
        return;
    }
    int pose = found ? sf_entry_pose_index(e, pose_name, strlen(pose_name)) : 0;
    if (pose < 0) {
        sf_http_respond_error(c, r, 404, "unknown pose",
                              "GET /v1/characters lists each character's poses");
        return;
    }
    int f = sf_http_negotiate(sf_http_header_value(r, "accept"), mesh_offers, 4);
    if (f < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "meshes come as application/x-draco, application/octet-stream, "
                              "model/obj or model/gltf-binary");
        return;
    }
    int stream = sf_api_mesh_stream(c, r, f == SF_MESH_FORMAT_DRACO, 1);
    int plain = stream < 0 ? 0 : sf_api_gltf_plain(c, r, f == SF_MESH_FORMAT_GLB);
    if (stream < 0 || plain < 0)
        return;
    if (stream == 2) /* weights: float32, whatever mesh type Accept preferred */
        f = SF_MESH_FORMAT_RAW;
    sf_error err = {0};
    sfp_buf mesh = {0};
    sf_mesh_format fmt = stream == 2 ? SF_MESH_FORMAT_WEIGHTS
                         : stream    ? SF_MESH_FORMAT_DRACO_STREAM_RAW
                         : plain     ? SF_MESH_FORMAT_GLB_PLAIN
                                     : (sf_mesh_format)f;
    char headers[160];
    snprintf(headers, sizeof headers, "Vary: Accept\r\n%s", stream == 1 ? "X-Sketchface-Mesh: stream\r\n" : "");
    if (stream == 2)
        snprintf(headers, sizeof headers,
                 "Vary: Accept\r\nX-Sketchface-Mesh: weights\r\nX-Sketchface-Basis: %08x\r\n",
                 (unsigned)e->model.morph.tag);
    if (sf_training_pose_encode(e, pose, fmt, &mesh, &err) != SF_OK)
        sf_http_respond_error(c, r, sf_status_of(err.code), "mesh encoding failed", err.message);
    else
        sf_http_respond(c, r, 200, mesh_offers[f], mesh.data, mesh.len, headers);
    sfp_buf_free(&mesh);
}
