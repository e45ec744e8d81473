/* The binary transport: one request frame out, the frame with the same
 * request id back (16-byte header, then the payload). */
#include <stdlib.h>
#include <string.h>

#include "sfc_internal.h"

/* Read exactly n bytes. */
static sfc_code recv_exact(sfc_client *c, unsigned char *buf, size_t n, int64_t deadline,
                           sfc_error *err)
{
    size_t at = 0;
    while (at < n) {
        size_t got;
        sfc_code rc = sfc_sock_recv(c, buf + at, n - at, &got, deadline, err);
        if (rc != SFC_OK)
            return rc;
        if (got == 0)
            return sfc_fail(err, SFC_ERR_IO, "%s closed the connection%s", c->host,
                            at ? " inside a reply frame" : "");
        at += got;
    }
    return SFC_OK;
}

static const char *type_name(unsigned t)
{
    switch (t) {
    case SFP_CHARACTERS: return "CHARACTERS";
    case SFP_POSE_REPLY: return "POSE_REPLY";
    case SFP_MESH_REPLY: return "MESH_REPLY";
    case SFP_ERROR: return "ERROR";
    default: return "unknown";
    }
}

sfc_code sfc_binary_call(sfc_client *c, const sfp_buf *req, uint32_t req_id, sfp_type expect,
                         unsigned char **payload, size_t *payload_len, int64_t deadline,
                         sfc_error *err)
{
    *payload = NULL;
    *payload_len = 0;
    sfc_code rc = sfc_sock_send(c, req->data, req->len, deadline, err);
    if (rc != SFC_OK)
        return rc;
    unsigned char head[SFP_HEADER_SIZE];
    if ((rc = recv_exact(c, head, sizeof head, deadline, err)) != SFC_OK)
        return rc;
    sfp_header h;
    sfp_status st = sfp_header_decode(head, sizeof head, SFC_MAX_REPLY, &h);
    if (st == SFP_BAD_MAGIC && memcmp(head, "HTTP/", 5) == 0)
        return sfc_fail(err, SFC_ERR_PROTOCOL,
                        "%s answered in HTTP: it is the HTTP port, not the binary one", c->host);
    if (st != SFP_OK)
        return sfc_fail(err, SFC_ERR_PROTOCOL, "reply frame header: %s", sfp_status_message(st));
    /* An SFP_ERROR with id 0 answers a request the server could not read. */
    if (h.request_id != req_id && !(h.type == SFP_ERROR && h.request_id == 0))
        return sfc_fail(err, SFC_ERR_PROTOCOL, "reply carries request id %u, expected %u",
                        (unsigned)h.request_id, (unsigned)req_id);
    unsigned char *p = malloc(h.length ? h.length : 1);
    if (!p)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory for a %u-byte reply",
                        (unsigned)h.length);
    if ((rc = recv_exact(c, p, h.length, deadline, err)) != SFC_OK) {
        free(p);
        return rc;
    }
    c->reused = 1;
    if (h.type == SFP_ERROR) {
        sfp_error_msg m;
        st = sfp_decode_error(p, h.length, &m);
        if (st != SFP_OK)
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "error frame: %s", sfp_status_message(st));
        else
            rc = sfc_server_error(err, m.status, m.error.s, m.error.len, m.detail.s,
                                  m.detail.len);
        free(p);
        return rc;
    }
    if (h.type != expect) {
        free(p);
        return sfc_fail(err, SFC_ERR_PROTOCOL, "reply is a %s frame (type 0x%02x), expected %s",
                        type_name(h.type), h.type, type_name(expect));
    }
    *payload = p;
    *payload_len = h.length;
    c->reply_version = h.version;
    return SFC_OK;
}
