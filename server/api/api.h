/* The HTTP API's handlers (routes.c dispatches to them) and what they
 * share. Each answers r on c with exactly one response, now or from a job. */
#ifndef SF_API_H
#define SF_API_H

#include "http_session.h"

struct json_t;
struct sf_entry;
struct sf_keyframes;

/* GET /v1/characters */
void sf_api_characters(sf_conn *c, sf_http_request *r);
/* GET /v1/characters/{id}: the JSON of one character (also in the list). */
struct json_t *sf_api_character_json(const struct sf_entry *e);
/* GET /v1/characters/{id}/mesh[?pose=NAME] */
void sf_api_mesh(sf_conn *c, sf_http_request *r, const struct sf_entry *e);
/* GET /v1/characters/{id}/basis.glb[?basis=TAG] (api_basis.c) */
void sf_api_basis(sf_conn *c, sf_http_request *r, const struct sf_entry *e);
/* POST /v1/characters/{id}/pose */
void sf_api_pose(sf_conn *c, sf_http_request *r, const char *id, size_t id_len);
/* An animation of e's keyframes k (NULL: parsed from r's JSON body; else
 * taken: *k is left empty) at ?fps=N (default 24): glTF (default), JSON or
 * Draco frames, as Accept asks, built in the compute pool (the loop only
 * sends it). POST /v1/characters/{id}/animate, and a session's animation. */
void sf_api_animate(sf_conn *c, sf_http_request *r, const struct sf_entry *e,
                    struct sf_keyframes *k);
/* /v1/sessions[/{id}[/ws|/animation|/animation.glb]] */
void sf_api_sessions(sf_conn *c, sf_http_request *r);
/* POST /v1/characters?id=NAME[&wait=1]: a glTF binary becomes a character
 * (api_uploads.c). */
void sf_api_upload(sf_conn *c, sf_http_request *r);
/* GET, HEAD or DELETE /v1/characters/{id}: a served character's JSON, or
 * the status of one not served (yet). */
void sf_api_character(sf_conn *c, sf_http_request *r, const char *id);
/* /v1/characters/{id}/features.tsv (GET, PUT) and contours.tsv (GET); e
 * the served character of id, or NULL. */
void sf_api_character_tables(sf_conn *c, sf_http_request *r, const char *id,
                             const struct sf_entry *e, const char *table);
/* {"id", "status", "message", "uploaded"} of a character not served. */
struct sf_character_status;
struct json_t *sf_api_status_json(const struct sf_character_status *st);
/* The handler's body limit: an upload's is its own (--max-upload-bytes). */
size_t sf_api_body_limit(const sf_conn *c, const sf_http_request *r);
/* GET /healthz (api_health.c) */
void sf_api_healthz(sf_conn *c, sf_http_request *r);
/* GET /metrics */
void sf_api_metrics(sf_conn *c, sf_http_request *r);

/* The mesh= query switch of mesh and pose routes: 1 for mesh=stream (a pose
 * stream frame, which needs a Draco reply: is_draco), 2 for mesh=weights
 * where weights_ok (the pose route), 0 for none or mesh=full; -1 after
 * answering 400 (an unknown value) or 406 (stream but Accept chose another
 * type). */
int sf_api_mesh_stream(sf_conn *c, sf_http_request *r, int is_draco, int weights_ok);
/* Which glTF a glTF reply (is_glb) is: 1, plain (no extension: what DCC
 * tools, assimp and gltfpack open), unless ?gltf=draco asks for the
 * KHR_draco_mesh_compression one (0); ?gltf=plain says so; anything else
 * answered 400 here: -1. 0 for other replies. */
int sf_api_gltf_plain(sf_conn *c, sf_http_request *r, int is_glb);

#endif
