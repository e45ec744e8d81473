/* The binary protocol: every decoder of proto/sketchface_proto.c on the
 * bytes after a frame header, a re-encode of what decoded (it must decode
 * again), and the whole input as a byte stream on a server's binary
 * connection (binary_session.c: framing, dispatch, posing, error frames). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "binary_session.h"
#include "fuzz_common.h"
#include "sketchface_proto.h"

#define CHECK(cond)                                                              \
    do {                                                                         \
        if (!(cond)) {                                                           \
            fprintf(stderr, "fuzz_proto: %s failed at line %d\n", #cond, __LINE__); \
            abort();                                                             \
        }                                                                        \
    } while (0)

FUZZ_INITIALIZE_WITH_SERVER

/* The payload of the one frame in b. */
static const unsigned char *payload_of(const sfp_buf *b, size_t *n)
{
    sfp_header h;
    CHECK(!b->failed && sfp_header_decode(b->data, b->len, b->len, &h) == SFP_OK);
    *n = h.length;
    return b->data + SFP_HEADER_SIZE;
}

static void decoders(const unsigned char *p, size_t n)
{
    size_t rn;
    const unsigned char *rp;
    sfp_error_msg e;
    if (sfp_decode_error(p, n, &e) == SFP_OK) {
        sfp_buf b = {0};
        char err[SFP_MAX_STRING + 1], det[SFP_MAX_STRING + 1];
        /* The encoder takes C strings: a decoded NUL ends them early. */
        memcpy(err, e.error.s, e.error.len);
        err[e.error.len] = 0;
        memcpy(det, e.detail.s, e.detail.len);
        det[e.detail.len] = 0;
        sfp_encode_error(&b, 7, e.status, err, det);
        rp = payload_of(&b, &rn);
        CHECK(sfp_decode_error(rp, rn, &e) == SFP_OK);
        sfp_buf_free(&b);
    }
    sfp_pose_request pr;
    if (sfp_decode_pose_request(p, n, &pr) == SFP_OK) {
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 7, &pr);
        rp = payload_of(&b, &rn);
        CHECK(rn == n && memcmp(rp, p, n) == 0); /* canonical: bit for bit */
        sfp_pose_request again;
        CHECK(sfp_decode_pose_request(rp, rn, &again) == SFP_OK);
        sfp_pose_request_free(&again);
        sfp_pose_request_free(&pr);
        sfp_buf_free(&b);
    }
    /* Versions 2 (local control) and 3 (dragged FPs): a payload that decodes
     * re-encodes to one that decodes again in the version the encoder chose,
     * and to the same bytes when that is the version read. */
    for (uint8_t v = 2; v <= 3; v++) {
        if (sfp_decode_pose_request_version(p, n, v, &pr) != SFP_OK)
            continue;
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 7, &pr);
        sfp_header h;
        CHECK(!b.failed && sfp_header_decode(b.data, b.len, b.len, &h) == SFP_OK);
        rp = payload_of(&b, &rn);
        CHECK(h.version != v || (rn == n && memcmp(rp, p, n) == 0));
        sfp_pose_request again;
        CHECK(sfp_decode_pose_request_version(rp, rn, h.version, &again) == SFP_OK);
        sfp_pose_request_free(&again);
        sfp_pose_request_free(&pr);
        sfp_buf_free(&b);
    }
    sfp_pose_reply rr;
    if (sfp_decode_pose_reply(p, n, &rr) == SFP_OK) {
        sfp_buf b = {0};
        sfp_encode_pose_reply(&b, 7, &rr);
        rp = payload_of(&b, &rn);
        sfp_pose_reply again;
        CHECK(sfp_decode_pose_reply(rp, rn, &again) == SFP_OK);
        sfp_pose_reply_free(&again);
        sfp_pose_reply_free(&rr);
        sfp_buf_free(&b);
    }
    sfp_mesh_request mq;
    if (sfp_decode_mesh_request(p, n, &mq) == SFP_OK) {
        sfp_buf b = {0};
        sfp_encode_mesh_request(&b, 7, &mq);
        rp = payload_of(&b, &rn);
        CHECK(sfp_decode_mesh_request(rp, rn, &mq) == SFP_OK);
        sfp_buf_free(&b);
    }
    sfp_mesh_reply mr;
    if (sfp_decode_mesh_reply(p, n, &mr) == SFP_OK) {
        sfp_buf b = {0};
        sfp_encode_mesh_reply(&b, 7, &mr);
        rp = payload_of(&b, &rn);
        CHECK(sfp_decode_mesh_reply(rp, rn, &mr) == SFP_OK);
        sfp_buf_free(&b);
    }
    /* Morph weights (mesh format 4): what decodes re-encodes, as one run per
     * non-zero run of 8 targets, to the same weights. */
    static float w[65536], again[65536];
    uint32_t basis, basis2;
    uint16_t nt, nt2;
    if (sfp_decode_weights(p, n, &basis, &nt, w, 65536) == SFP_OK) {
        uint16_t first[8192];
        uint16_t nb = (uint16_t)((nt + 7) / 8);
        for (int k = 0; k < nb; k++)
            first[k] = (uint16_t)(8 * k);
        sfp_buf b = {0};
        sfp_put_weights(&b, basis, nt, w, nb, first);
        CHECK(!b.failed);
        CHECK(sfp_decode_weights(b.data, b.len, &basis2, &nt2, again, 65536) == SFP_OK);
        CHECK(basis2 == basis && nt2 == nt);
        for (int t = 0; t < nt; t++)
            CHECK(w[t] == again[t]); /* a run of zeros, -0 among them, is left out */
        sfp_buf_free(&b);
    }
    sfp_characters ch;
    if (sfp_decode_characters(p, n, &ch) == SFP_OK) {
        sfp_buf b = {0};
        sfp_encode_characters(&b, 7, &ch);
        rp = payload_of(&b, &rn);
        sfp_characters again;
        CHECK(sfp_decode_characters(rp, rn, &again) == SFP_OK);
        sfp_characters_free(&again);
        sfp_characters_free(&ch);
        sfp_buf_free(&b);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sfp_header h;
    sfp_status st = sfp_header_decode(data, size, SFP_DEFAULT_MAX_PAYLOAD, &h);
    if (st == SFP_OK || size >= SFP_HEADER_SIZE)
        decoders(data + SFP_HEADER_SIZE, size - SFP_HEADER_SIZE);
    else
        decoders(data, size);
    /* The same bytes as a client's stream on the binary port. */
    sf_conn *c = sf_conn_new_detached(fuzz_server(), &fuzz_binary_service);
    CHECK(c);
    sfp_buf out = {0};
    sf_conn_pump(c, data, size, &out);
    /* Whatever the server said is whole frames. */
    for (size_t off = 0; off < out.len;) {
        CHECK(sfp_header_decode(out.data + off, out.len - off, SFP_DEFAULT_MAX_PAYLOAD, &h) ==
              SFP_OK);
        off += SFP_HEADER_SIZE + h.length;
        CHECK(off <= out.len);
    }
    if (getenv("FUZZ_SHOW")) /* what the server said, for looking at seeds */
        fwrite(out.data ? (const void *)out.data : "", 1, out.len, stderr);
    sfp_buf_free(&out);
    sf_conn_free(c);
    return 0;
}
