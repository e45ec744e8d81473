/* GET /v1/characters/{id}/basis.glb[?basis=TAG][&compress=meshopt]: the
 * morph basis weights replies refer to (basis_glb.h). Its ETag is the basis
 * tag, which every weights reply carries; under ?basis=TAG (the URL the
 * character's JSON gives) it is immutable, so a browser fetches it once per
 * model. compress=meshopt: the EXT_meshopt_compression variant. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api.h"
#include "basis_cache.h"
#include "http_request.h"
#include "media_types.h"
#include "pose_job.h"
#include "registry.h"
#include "server.h"

typedef struct basis_job {
    sf_job job;              /* job.owner: the connection, NULL once it closed */
    const sf_entry *entry;
    int variant;             /* SF_BASIS_PLAIN or SF_BASIS_MESHOPT */
    const sf_gltf_buf *glb;  /* the result: the cache's, NULL on failure */
    sf_error err;
    char headers[192];
} basis_job;

/* The variants are two representations of one basis: their ETags differ by
 * a suffix, and a cache keeps them apart by the query that asked. */
static void basis_etag(const sf_entry *e, int variant, char *out, size_t cap)
{
    snprintf(out, cap, "\"%08x%s\"", (unsigned)e->model.morph.tag,
             variant == SF_BASIS_MESHOPT ? "-meshopt" : "");
}

static void basis_headers(const char *etag, int versioned, char *out, size_t cap)
{
    snprintf(out, cap, "ETag: %s\r\nCache-Control: %s\r\n", etag,
             versioned ? "public, max-age=31536000, immutable" : "no-cache");
}

static void send_basis(sf_conn *c, sf_http_request *r, const sf_gltf_buf *glb, const char *headers)
{
    sf_http_respond(c, r, 200, SF_MEDIA_GLB, glb->data, glb->len, headers);
}

static void basis_run(sf_job *job)
{
    basis_job *j = (basis_job *)job;
    j->glb = sf_basis_cache_get(j->entry->basis, j->variant, &j->entry->model, &j->err);
}

static void basis_done(sf_job *job)
{
    basis_job *j = (basis_job *)job;
    sf_conn *c = job->owner;
    if (c) {
        c->job = NULL;
        sf_http_request *r = sf_http_current_request(c);
        if (j->glb)
            send_basis(c, r, j->glb, j->headers);
        else
            sf_http_respond_error(c, r, 503, "the basis could not be built", j->err.message);
    }
    sf_entry_release(j->entry);
    free(j);
    if (c)
        sf_conn_progress(c);
}

/* If-None-Match lists etag (or is "*"). */
static int not_modified(const sf_http_request *r, const char *etag)
{
    const char *inm = sf_http_header_value(r, "if-none-match");
    return inm && (strstr(inm, etag) || strcmp(inm, "*") == 0);
}

void sf_api_basis(sf_conn *c, sf_http_request *r, const sf_entry *e)
{
    char want[16], how[16], etag[32], headers[192];
    unsigned tag = (unsigned)e->model.morph.tag;
    int q = sf_http_query_param(r, "basis", want, sizeof want);
    int cq = sf_http_query_param(r, "compress", how, sizeof how);
    if (cq < 0 || (cq > 0 && strcmp(how, "meshopt") != 0 && strcmp(how, "none") != 0)) {
        sf_http_respond_error(c, r, 400, "bad query",
                              "compress= takes meshopt (EXT_meshopt_compression) or none");
        return;
    }
    int variant = cq > 0 && strcmp(how, "meshopt") == 0 ? SF_BASIS_MESHOPT : SF_BASIS_PLAIN;
    basis_etag(e, variant, etag, sizeof etag);
    if (q < 0 || (q > 0 && strtoul(want, NULL, 16) != tag)) {
        char detail[160];
        snprintf(detail, sizeof detail,
                 "this server's basis for %s is %08x (the model changed: load that one)", e->id,
                 tag);
        sf_http_respond_error(c, r, 404, "no such basis", detail);
        return;
    }
    basis_headers(etag, q > 0, headers, sizeof headers);
    if (not_modified(r, etag)) {
        sf_http_respond(c, r, 304, SF_MEDIA_GLB, NULL, 0, headers);
        return;
    }
    const sf_gltf_buf *glb = sf_basis_cache_peek(e->basis, variant);
    if (glb) {
        send_basis(c, r, glb, headers);
        return;
    }
    basis_job *j = calloc(1, sizeof *j);
    if (!j) {
        sf_http_respond_error(c, r, 503, "out of memory", "");
        return;
    }
    j->entry = sf_entry_hold(e);
    j->variant = variant;
    memcpy(j->headers, headers, sizeof headers);
    j->job.run = basis_run;
    j->job.done = basis_done;
    sf_conn_job_submit(c, &j->job);
}
