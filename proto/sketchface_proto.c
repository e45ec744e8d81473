/* The sketchface binary protocol codec (layouts in PROTOCOL.md).
 *
 * Encoding appends to a growable sfp_buf, byte by byte in little-endian
 * order, so it is independent of the host's byte order and alignment.
 *
 * Decoding walks a payload twice with the same per-message walk function:
 * the first walk validates every field and counts the array elements the
 * message needs, the second fills one block allocated for all of them. So
 * nothing is allocated for a payload that is not valid, and a count is only
 * believed once the bytes it claims are known to be there. */
#include "sketchface_proto.h"

#include <stdlib.h>
#include <string.h>

#define TRY(expr)                                                              \
    do {                                                                       \
        sfp_status try_status_ = (expr);                                       \
        if (try_status_ != SFP_OK)                                             \
            return try_status_;                                                \
    } while (0)

const char *sfp_status_message(sfp_status s)
{
    switch (s) {
    case SFP_OK: return "ok";
    case SFP_NEED_MORE: return "incomplete frame header";
    case SFP_BAD_MAGIC: return "not a sketchface frame (bad magic)";
    case SFP_BAD_VERSION: return "unsupported protocol version";
    case SFP_TOO_LARGE: return "frame payload too large";
    case SFP_TRUNCATED: return "payload ends inside a field";
    case SFP_TRAILING: return "bytes left after the last field";
    case SFP_BAD_VALUE: return "a field is out of range";
    case SFP_UNKNOWN_TYPE: return "unknown message type";
    case SFP_NOMEM: return "out of memory";
    }
    return "unknown status";
}

/* ---- Little-endian byte access ---- */

static uint16_t load_u16(const unsigned char *p)
{
    return (uint16_t)(p[0] | (unsigned)p[1] << 8);
}

static uint32_t load_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
           (uint32_t)p[3] << 24;
}

static void store_u32(unsigned char *p, uint32_t v)
{
    p[0] = (unsigned char)v;
    p[1] = (unsigned char)(v >> 8);
    p[2] = (unsigned char)(v >> 16);
    p[3] = (unsigned char)(v >> 24);
}

sfp_status sfp_header_decode(const void *data, size_t n, size_t max_payload,
                             sfp_header *h)
{
    if (n < SFP_HEADER_SIZE)
        return SFP_NEED_MORE;
    const unsigned char *p = data;
    /* Filled before any check, so a server can answer a bad version or an
     * oversized frame with the request id it carried. */
    h->version = p[4];
    h->type = p[5];
    h->flags = load_u16(p + 6);
    h->request_id = load_u32(p + 8);
    h->length = load_u32(p + 12);
    if (load_u32(p) != SFP_MAGIC)
        return SFP_BAD_MAGIC;
    if (h->version < SFP_VERSION || h->version > SFP_VERSION_MAX)
        return SFP_BAD_VERSION;
    if (h->length > max_payload)
        return SFP_TOO_LARGE;
    return SFP_OK;
}

/* ---- Output buffer ---- */

void sfp_buf_free(sfp_buf *b)
{
    free(b->data);
    memset(b, 0, sizeof *b);
}

/* Room for k more bytes at b->data + b->len, or 0 (and b->failed set). */
static int reserve(sfp_buf *b, size_t k)
{
    if (b->failed)
        return 0;
    if (k > SIZE_MAX - b->len) {
        b->failed = 1;
        return 0;
    }
    size_t need = b->len + k;
    if (need <= b->cap)
        return 1;
    size_t cap = b->cap ? b->cap : 256;
    while (cap < need) {
        if (cap > SIZE_MAX / 2) {
            cap = need;
            break;
        }
        cap *= 2;
    }
    unsigned char *data = realloc(b->data, cap);
    if (!data) {
        b->failed = 1;
        return 0;
    }
    b->data = data;
    b->cap = cap;
    return 1;
}

void sfp_put_bytes(sfp_buf *b, const void *p, size_t n)
{
    if (n == 0 || !reserve(b, n))
        return;
    memcpy(b->data + b->len, p, n);
    b->len += n;
}

void sfp_put_u8(sfp_buf *b, uint8_t v)
{
    sfp_put_bytes(b, &v, 1);
}

void sfp_put_u16(sfp_buf *b, uint16_t v)
{
    unsigned char p[2] = {(unsigned char)v, (unsigned char)(v >> 8)};
    sfp_put_bytes(b, p, 2);
}

void sfp_put_u32(sfp_buf *b, uint32_t v)
{
    unsigned char p[4];
    store_u32(p, v);
    sfp_put_bytes(b, p, 4);
}

void sfp_put_f32(sfp_buf *b, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    sfp_put_u32(b, bits);
}

void sfp_put_str(sfp_buf *b, const char *s, size_t len)
{
    if (!s)
        len = 0;
    if (len > SFP_MAX_STRING)
        len = SFP_MAX_STRING;
    sfp_put_u16(b, (uint16_t)len);
    sfp_put_bytes(b, s, len);
}

static void put_sfp_str(sfp_buf *b, sfp_str s)
{
    sfp_put_str(b, s.s, s.len);
}

size_t sfp_frame_begin(sfp_buf *b, sfp_type type, uint32_t request_id)
{
    size_t offset = b->len;
    sfp_put_u32(b, SFP_MAGIC);
    sfp_put_u8(b, SFP_VERSION);
    sfp_put_u8(b, (uint8_t)type);
    sfp_put_u16(b, 0);
    sfp_put_u32(b, request_id);
    sfp_put_u32(b, 0); /* payload length, patched by sfp_frame_end */
    return offset;
}

/* The header of the frame at frame_offset, or NULL (a failed or short buffer). */
static unsigned char *frame_header(sfp_buf *b, size_t frame_offset)
{
    if (b->failed || frame_offset > b->len || b->len - frame_offset < SFP_HEADER_SIZE)
        return NULL;
    return b->data + frame_offset;
}

void sfp_frame_set_flags(sfp_buf *b, size_t frame_offset, uint16_t flags)
{
    unsigned char *h = frame_header(b, frame_offset);
    if (h)
        h[6] = (unsigned char)flags, h[7] = (unsigned char)(flags >> 8);
}

void sfp_frame_set_version(sfp_buf *b, size_t frame_offset, uint8_t version)
{
    unsigned char *h = frame_header(b, frame_offset);
    if (h)
        h[4] = version;
}

void sfp_frame_end(sfp_buf *b, size_t frame_offset)
{
    if (b->failed || frame_offset > b->len ||
        b->len - frame_offset < SFP_HEADER_SIZE)
        return;
    size_t length = b->len - frame_offset - SFP_HEADER_SIZE;
    if (length > UINT32_MAX) {
        b->failed = 1; /* not representable: the frame is unusable */
        return;
    }
    store_u32(b->data + frame_offset + 12, (uint32_t)length);
}

/* ---- Reading a payload ---- */

typedef struct reader {
    const unsigned char *p;
    size_t n, at;
} reader;

static reader reader_of(const void *payload, size_t n)
{
    reader r = {payload, payload ? n : 0, 0};
    return r;
}

static size_t remaining(const reader *r)
{
    return r->n - r->at;
}

static sfp_status take(reader *r, size_t k, const unsigned char **out)
{
    if (remaining(r) < k)
        return SFP_TRUNCATED;
    *out = r->p ? r->p + r->at : NULL;
    r->at += k;
    return SFP_OK;
}

static sfp_status get_u8(reader *r, uint8_t *v)
{
    const unsigned char *p;
    TRY(take(r, 1, &p));
    *v = p[0];
    return SFP_OK;
}

static sfp_status get_u16(reader *r, uint16_t *v)
{
    const unsigned char *p;
    TRY(take(r, 2, &p));
    *v = load_u16(p);
    return SFP_OK;
}

static sfp_status get_i16(reader *r, int16_t *v)
{
    uint16_t u;
    TRY(get_u16(r, &u));
    *v = u <= INT16_MAX ? (int16_t)u : (int16_t)((int32_t)u - 65536);
    return SFP_OK;
}

static sfp_status get_u32(reader *r, uint32_t *v)
{
    const unsigned char *p;
    TRY(take(r, 4, &p));
    *v = load_u32(p);
    return SFP_OK;
}

/* A float32 that must be finite (all-ones exponent: inf or NaN). */
static sfp_status get_f32(reader *r, float *v)
{
    uint32_t bits;
    TRY(get_u32(r, &bits));
    if ((bits & 0x7f800000u) == 0x7f800000u)
        return SFP_BAD_VALUE;
    memcpy(v, &bits, sizeof *v);
    return SFP_OK;
}

static sfp_status get_f32s(reader *r, float *v, size_t count)
{
    for (size_t i = 0; i < count; i++)
        TRY(get_f32(r, &v[i]));
    return SFP_OK;
}

static sfp_status get_str(reader *r, sfp_str *s)
{
    uint16_t len;
    const unsigned char *p;
    TRY(get_u16(r, &len));
    TRY(take(r, len, &p));
    s->s = (const char *)p;
    s->len = len;
    return SFP_OK;
}

/* A count of elements of at least min_bytes each: more than the payload has
 * left is a truncation, found before anything is sized by it. */
static sfp_status check_count(const reader *r, uint32_t count, size_t min_bytes)
{
    return count > remaining(r) / min_bytes ? SFP_TRUNCATED : SFP_OK;
}

static sfp_status check_end(const reader *r)
{
    return r->at == r->n ? SFP_OK : SFP_TRAILING;
}

static sfp_status check_mesh_format(uint8_t f)
{
    return f <= SFP_MESH_WEIGHTS ? SFP_OK : SFP_BAD_VALUE;
}

/* No mesh has no bytes; a raw mesh is whole xyz float32 triples. */
static sfp_status check_mesh_size(uint8_t format, uint32_t size)
{
    if (format == SFP_MESH_NONE && size != 0)
        return SFP_BAD_VALUE;
    if (format == SFP_MESH_RAW && size % 12 != 0)
        return SFP_BAD_VALUE;
    if (format == SFP_MESH_WEIGHTS && size < 8)
        return SFP_BAD_VALUE;
    return SFP_OK;
}

void sfp_put_weights(sfp_buf *b, uint32_t basis, uint16_t n_targets, const float *w,
                     uint16_t n_blocks, const uint16_t *block_first)
{
    uint16_t n_runs = 0;
    for (int k = 0; k < n_blocks; k++) {
        int end = k + 1 < n_blocks ? block_first[k + 1] : n_targets, any = 0;
        for (int t = block_first[k]; t < end && !any; t++)
            any = w[t] != 0.0f;
        n_runs += any;
    }
    sfp_put_u32(b, basis);
    sfp_put_u16(b, n_targets);
    sfp_put_u16(b, n_runs);
    for (int k = 0; k < n_blocks; k++) {
        int end = k + 1 < n_blocks ? block_first[k + 1] : n_targets, any = 0;
        for (int t = block_first[k]; t < end && !any; t++)
            any = w[t] != 0.0f;
        if (!any)
            continue;
        sfp_put_u16(b, block_first[k]);
        sfp_put_u16(b, (uint16_t)(end - block_first[k]));
        for (int t = block_first[k]; t < end; t++)
            sfp_put_f32(b, w[t]);
    }
}

sfp_status sfp_decode_weights(const void *mesh, size_t n, uint32_t *basis, uint16_t *n_targets,
                              float *w, size_t cap)
{
    reader r = {mesh, n, 0};
    uint16_t runs;
    TRY(get_u32(&r, basis));
    TRY(get_u16(&r, n_targets));
    TRY(get_u16(&r, &runs));
    if (*n_targets > cap)
        return SFP_BAD_VALUE;
    for (size_t t = 0; t < cap; t++)
        w[t] = 0.0f;
    size_t next = 0; /* runs ascend and do not overlap */
    for (int k = 0; k < runs; k++) {
        uint16_t first, count;
        TRY(get_u16(&r, &first));
        TRY(get_u16(&r, &count));
        if (first < next || (size_t)first + count > *n_targets)
            return SFP_BAD_VALUE;
        TRY(check_count(&r, count, 4));
        TRY(get_f32s(&r, w + first, count));
        next = (size_t)first + count;
    }
    return check_end(&r);
}

/* ---- The one block a decoded message owns ---- */

typedef struct block {
    size_t size;
    unsigned char *base;
} block;

/* Reserve room for count elements of elem_size bytes, each array starting
 * at the strictest alignment; returns the array's offset in the block. */
static size_t block_add(block *b, size_t count, size_t elem_size, int *overflow)
{
    const size_t align = _Alignof(max_align_t);
    size_t offset = (b->size + align - 1) / align * align;
    if (offset < b->size || (elem_size && count > (SIZE_MAX - offset) / elem_size)) {
        *overflow = 1;
        return 0;
    }
    b->size = offset + count * elem_size;
    return offset;
}

static sfp_status block_alloc(block *b, int overflow)
{
    if (overflow)
        return SFP_NOMEM;
    b->base = b->size ? malloc(b->size) : NULL;
    return b->size && !b->base ? SFP_NOMEM : SFP_OK;
}

/* The array at offset, or NULL when it is empty. */
static void *block_at(const block *b, size_t offset, size_t count)
{
    return count ? b->base + offset : NULL;
}

/* ---- SFP_ERROR ---- */

void sfp_encode_error(sfp_buf *b, uint32_t request_id, uint16_t status,
                      const char *error, const char *detail)
{
    size_t f = sfp_frame_begin(b, SFP_ERROR, request_id);
    sfp_put_u16(b, status);
    sfp_put_str(b, error, error ? strlen(error) : 0);
    sfp_put_str(b, detail, detail ? strlen(detail) : 0);
    sfp_frame_end(b, f);
}

sfp_status sfp_decode_error(const void *payload, size_t n, sfp_error_msg *m)
{
    memset(m, 0, sizeof *m);
    reader r = reader_of(payload, n);
    TRY(get_u16(&r, &m->status));
    if (m->status < 400 || m->status > 599)
        return SFP_BAD_VALUE;
    TRY(get_str(&r, &m->error));
    TRY(get_str(&r, &m->detail));
    return check_end(&r);
}

/* ---- SFP_POSE ---- */

uint8_t sfp_pose_request_version(const sfp_pose_request *r)
{
    return r->n_dragged                                               ? SFP_VERSION_3
           : r->rest || r->base_kind || r->n_pins || r->n_pin_regions ? SFP_VERSION_2
                                                                      : SFP_VERSION;
}

void sfp_encode_pose_request(sfp_buf *b, uint32_t request_id, const sfp_pose_request *r)
{
    uint8_t version = sfp_pose_request_version(r);
    size_t f = sfp_frame_begin(b, SFP_POSE, request_id);
    sfp_frame_set_version(b, f, version);
    put_sfp_str(b, r->character);
    sfp_put_u8(b, r->view_kind);
    if (r->view_kind == SFP_VIEW_NAMED) {
        put_sfp_str(b, r->view_name);
    } else if (r->view_kind == SFP_VIEW_AXES) {
        for (int i = 0; i < 3; i++)
            sfp_put_f32(b, r->right[i]);
        for (int i = 0; i < 3; i++)
            sfp_put_f32(b, r->up[i]);
    } /* any other kind is written as given, for the decoder to refuse */
    sfp_put_u8(b, r->method);
    sfp_put_u8(b, r->mesh_format);
    sfp_put_u16(b, r->n_strokes);
    for (uint16_t s = 0; s < r->n_strokes; s++) {
        sfp_put_u32(b, r->strokes[s].n);
        for (size_t i = 0; i < 2 * (size_t)r->strokes[s].n; i++)
            sfp_put_f32(b, r->strokes[s].uv[i]);
    }
    sfp_put_u16(b, r->n_fixed);
    for (uint16_t i = 0; i < r->n_fixed; i++) {
        sfp_put_u16(b, r->fixed[i].feature);
        for (int k = 0; k < 3; k++)
            sfp_put_f32(b, r->fixed[i].xyz[k]);
    }
    if (version >= SFP_VERSION_2) {
        sfp_put_u8(b, r->rest);
        sfp_put_u8(b, r->base_kind);
        if (r->base_kind == SFP_BASE_POSE) {
            put_sfp_str(b, r->base_pose);
        } else if (r->base_kind == SFP_BASE_FPS) {
            sfp_put_u16(b, r->n_base);
            for (size_t i = 0; i < 3 * (size_t)r->n_base; i++)
                sfp_put_f32(b, r->base_fps[i]);
        } /* any other kind is written as given, for the decoder to refuse */
        sfp_put_u16(b, r->n_pins);
        for (uint16_t i = 0; i < r->n_pins; i++)
            sfp_put_u16(b, r->pins[i]);
        sfp_put_u16(b, r->n_pin_regions);
        for (uint16_t i = 0; i < r->n_pin_regions; i++)
            put_sfp_str(b, r->pin_regions[i]);
    }
    if (version >= SFP_VERSION_3) {
        sfp_put_u16(b, r->n_dragged);
        for (uint16_t i = 0; i < r->n_dragged; i++) {
            sfp_put_u16(b, r->dragged[i].feature);
            sfp_put_f32(b, r->dragged[i].uv[0]);
            sfp_put_f32(b, r->dragged[i].uv[1]);
        }
    }
    sfp_frame_end(b, f);
}

/* Where the second walk puts the arrays (all NULL on the first). */
typedef struct pose_request_fill {
    float *uv, *base_fps;
    uint16_t *pins;
    sfp_str *pin_regions;
    sfp_dragged_fp *dragged;
} pose_request_fill;

/* Version 3's dragged FPs, after the local control. */
static sfp_status walk_dragged(reader *r, sfp_pose_request *m, const pose_request_fill *fill)
{
    TRY(get_u16(r, &m->n_dragged));
    TRY(check_count(r, m->n_dragged, 10));
    for (uint16_t i = 0; i < m->n_dragged; i++) {
        sfp_dragged_fp d;
        TRY(get_u16(r, &d.feature));
        TRY(get_f32s(r, d.uv, 2));
        if (fill)
            fill->dragged[i] = d;
    }
    if (fill)
        m->dragged = fill->dragged;
    return SFP_OK;
}

/* Version 2's local control, after the fixed FPs. */
static sfp_status walk_local_control(reader *r, sfp_pose_request *m,
                                     const pose_request_fill *fill)
{
    TRY(get_u8(r, &m->rest));
    if (m->rest > SFP_REST_KEEP)
        return SFP_BAD_VALUE;
    TRY(get_u8(r, &m->base_kind));
    if (m->base_kind == SFP_BASE_POSE) {
        TRY(get_str(r, &m->base_pose));
    } else if (m->base_kind == SFP_BASE_FPS) {
        TRY(get_u16(r, &m->n_base));
        TRY(check_count(r, m->n_base, 12));
        for (uint16_t i = 0; i < m->n_base; i++) {
            float xyz[3];
            TRY(get_f32s(r, xyz, 3));
            if (fill)
                memcpy(fill->base_fps + 3 * (size_t)i, xyz, sizeof xyz);
        }
        if (fill)
            m->base_fps = fill->base_fps;
    } else if (m->base_kind != SFP_BASE_NONE) {
        return SFP_BAD_VALUE;
    }
    TRY(get_u16(r, &m->n_pins));
    TRY(check_count(r, m->n_pins, 2));
    for (uint16_t i = 0; i < m->n_pins; i++) {
        uint16_t pin;
        TRY(get_u16(r, &pin));
        if (fill)
            fill->pins[i] = pin;
    }
    if (fill)
        m->pins = fill->pins;
    TRY(get_u16(r, &m->n_pin_regions));
    TRY(check_count(r, m->n_pin_regions, 2)); /* empty names */
    for (uint16_t i = 0; i < m->n_pin_regions; i++) {
        sfp_str name;
        TRY(get_str(r, &name));
        if (fill)
            fill->pin_regions[i] = name;
    }
    if (fill)
        m->pin_regions = fill->pin_regions;
    return SFP_OK;
}

static sfp_status walk_pose_request(reader *r, uint8_t version, sfp_pose_request *m,
                                    const pose_request_fill *fill, size_t *n_points)
{
    TRY(get_str(r, &m->character));
    TRY(get_u8(r, &m->view_kind));
    if (m->view_kind == SFP_VIEW_NAMED) {
        TRY(get_str(r, &m->view_name));
    } else if (m->view_kind == SFP_VIEW_AXES) {
        TRY(get_f32s(r, m->right, 3));
        TRY(get_f32s(r, m->up, 3));
    } else {
        return SFP_BAD_VALUE;
    }
    TRY(get_u8(r, &m->method));
    if (m->method > 1)
        return SFP_BAD_VALUE;
    TRY(get_u8(r, &m->mesh_format));
    TRY(check_mesh_format(m->mesh_format));
    TRY(get_u16(r, &m->n_strokes));
    TRY(check_count(r, m->n_strokes, 4)); /* strokes without points */
    *n_points = 0;
    for (uint16_t s = 0; s < m->n_strokes; s++) {
        uint32_t n;
        TRY(get_u32(r, &n));
        TRY(check_count(r, n, 8));
        float *uv = fill && n ? fill->uv + 2 * *n_points : NULL;
        for (uint32_t i = 0; i < n; i++) {
            float p[2];
            TRY(get_f32s(r, p, 2));
            if (uv)
                memcpy(uv + 2 * (size_t)i, p, sizeof p);
        }
        if (fill) {
            m->strokes[s].n = n;
            m->strokes[s].uv = uv;
        }
        *n_points += n;
    }
    TRY(get_u16(r, &m->n_fixed));
    TRY(check_count(r, m->n_fixed, 2 + 12));
    for (uint16_t i = 0; i < m->n_fixed; i++) {
        sfp_fixed_fp fp;
        TRY(get_u16(r, &fp.feature));
        TRY(get_f32s(r, fp.xyz, 3));
        if (fill)
            m->fixed[i] = fp;
    }
    if (version >= SFP_VERSION_2)
        TRY(walk_local_control(r, m, fill));
    if (version >= SFP_VERSION_3)
        TRY(walk_dragged(r, m, fill));
    return check_end(r);
}

sfp_status sfp_decode_pose_request_version(const void *payload, size_t n, uint8_t version,
                                           sfp_pose_request *m)
{
    memset(m, 0, sizeof *m);
    if (version < SFP_VERSION || version > SFP_VERSION_MAX)
        return SFP_BAD_VERSION;
    reader r = reader_of(payload, n);
    size_t n_points;
    sfp_status s = walk_pose_request(&r, version, m, NULL, &n_points);
    if (s != SFP_OK) {
        memset(m, 0, sizeof *m);
        return s;
    }
    block b = {0};
    int overflow = 0;
    size_t strokes_at = block_add(&b, m->n_strokes, sizeof *m->strokes, &overflow);
    size_t fixed_at = block_add(&b, m->n_fixed, sizeof *m->fixed, &overflow);
    size_t uv_at = block_add(&b, n_points, 2 * sizeof(float), &overflow);
    size_t base_at = block_add(&b, m->n_base, 3 * sizeof(float), &overflow);
    size_t pins_at = block_add(&b, m->n_pins, sizeof(uint16_t), &overflow);
    size_t regions_at = block_add(&b, m->n_pin_regions, sizeof(sfp_str), &overflow);
    size_t dragged_at = block_add(&b, m->n_dragged, sizeof(sfp_dragged_fp), &overflow);
    if ((s = block_alloc(&b, overflow)) != SFP_OK) {
        memset(m, 0, sizeof *m);
        return s;
    }
    m->strokes = block_at(&b, strokes_at, m->n_strokes);
    m->fixed = block_at(&b, fixed_at, m->n_fixed);
    m->storage_ = b.base;
    pose_request_fill fill = {block_at(&b, uv_at, n_points), block_at(&b, base_at, m->n_base),
                              block_at(&b, pins_at, m->n_pins),
                              block_at(&b, regions_at, m->n_pin_regions),
                              block_at(&b, dragged_at, m->n_dragged)};
    r = reader_of(payload, n);
    return walk_pose_request(&r, version, m, &fill, &n_points); /* valid: cannot fail */
}

sfp_status sfp_decode_pose_request(const void *payload, size_t n, sfp_pose_request *m)
{
    return sfp_decode_pose_request_version(payload, n, SFP_VERSION, m);
}

void sfp_pose_request_free(sfp_pose_request *m)
{
    free(m->storage_);
    memset(m, 0, sizeof *m);
}

/* ---- SFP_POSE_REPLY ---- */

void sfp_encode_pose_reply(sfp_buf *b, uint32_t request_id, const sfp_pose_reply *r)
{
    size_t f = sfp_frame_begin(b, SFP_POSE_REPLY, request_id);
    sfp_put_u16(b, r->component);
    sfp_put_u16(b, r->n_features);
    for (size_t i = 0; i < 3 * (size_t)r->n_features; i++)
        sfp_put_f32(b, r->fps[i]);
    for (int i = 0; i < 4; i++)
        sfp_put_f32(b, r->stage_ms[i]);
    sfp_put_u16(b, r->n_strokes);
    for (uint16_t s = 0; s < r->n_strokes; s++) {
        const sfp_stroke_labels *l = &r->strokes[s];
        sfp_put_u32(b, l->n_points);
        for (uint32_t i = 0; i < l->n_points; i++)
            sfp_put_u16(b, (uint16_t)l->point_feature[i]);
        sfp_put_u16(b, l->n_placed);
        for (uint16_t i = 0; i < l->n_placed; i++) {
            sfp_put_u16(b, l->placed[i].feature);
            sfp_put_f32(b, l->placed[i].uv[0]);
            sfp_put_f32(b, l->placed[i].uv[1]);
        }
    }
    sfp_put_u8(b, r->mesh_format);
    sfp_put_u32(b, r->mesh_size);
    sfp_put_bytes(b, r->mesh, r->mesh_size);
    if (r->n_rig > 0) { /* version 2: the rig's weights */
        sfp_frame_set_version(b, f, SFP_VERSION_2);
        sfp_put_u16(b, r->n_rig);
        for (uint16_t i = 0; i < r->n_rig; i++)
            sfp_put_f32(b, r->rig_weights[i]);
        sfp_put_f32(b, r->rig_residual_cm);
    }
    sfp_frame_end(b, f);
}

/* Where the second walk puts the per-stroke arrays (NULL on the first). */
typedef struct pose_reply_fill {
    int16_t *point_feature;
    sfp_placed *placed;
    float *rig;
} pose_reply_fill;

typedef struct pose_reply_counts {
    size_t points, placed;
} pose_reply_counts;

static sfp_status walk_pose_reply(reader *r, uint8_t version, sfp_pose_reply *m,
                                  const pose_reply_fill *fill, pose_reply_counts *c)
{
    TRY(get_u16(r, &m->component));
    TRY(get_u16(r, &m->n_features));
    TRY(check_count(r, m->n_features, 12));
    for (uint16_t i = 0; i < m->n_features; i++) {
        float xyz[3];
        TRY(get_f32s(r, xyz, 3));
        if (fill)
            memcpy(m->fps + 3 * (size_t)i, xyz, sizeof xyz);
    }
    TRY(get_f32s(r, m->stage_ms, 4));
    TRY(get_u16(r, &m->n_strokes));
    TRY(check_count(r, m->n_strokes, 4 + 2)); /* strokes without points or FPs */
    c->points = c->placed = 0;
    for (uint16_t s = 0; s < m->n_strokes; s++) {
        sfp_stroke_labels l = {0};
        TRY(get_u32(r, &l.n_points));
        TRY(check_count(r, l.n_points, 2));
        if (fill && l.n_points)
            l.point_feature = fill->point_feature + c->points;
        for (uint32_t i = 0; i < l.n_points; i++) {
            int16_t feature;
            TRY(get_i16(r, &feature));
            if (feature < -1 || feature >= (int32_t)m->n_features)
                return SFP_BAD_VALUE;
            if (l.point_feature)
                l.point_feature[i] = feature;
        }
        TRY(get_u16(r, &l.n_placed));
        TRY(check_count(r, l.n_placed, 10));
        if (fill && l.n_placed)
            l.placed = fill->placed + c->placed;
        for (uint16_t i = 0; i < l.n_placed; i++) {
            sfp_placed p;
            TRY(get_u16(r, &p.feature));
            if (p.feature >= m->n_features)
                return SFP_BAD_VALUE;
            TRY(get_f32s(r, p.uv, 2));
            if (l.placed)
                l.placed[i] = p;
        }
        if (fill)
            m->strokes[s] = l;
        c->points += l.n_points;
        c->placed += l.n_placed;
    }
    TRY(get_u8(r, &m->mesh_format));
    TRY(check_mesh_format(m->mesh_format));
    TRY(get_u32(r, &m->mesh_size));
    TRY(check_mesh_size(m->mesh_format, m->mesh_size));
    TRY(take(r, m->mesh_size, &m->mesh));
    if (m->mesh_size == 0)
        m->mesh = NULL;
    if (version >= SFP_VERSION_2) {
        TRY(get_u16(r, &m->n_rig));
        TRY(check_count(r, m->n_rig, 4));
        if (fill)
            m->rig_weights = m->n_rig ? fill->rig : NULL;
        for (uint16_t i = 0; i < m->n_rig; i++) {
            float w;
            TRY(get_f32s(r, &w, 1));
            if (fill)
                m->rig_weights[i] = w;
        }
        TRY(get_f32s(r, &m->rig_residual_cm, 1));
    }
    return check_end(r);
}

sfp_status sfp_decode_pose_reply(const void *payload, size_t n, sfp_pose_reply *m)
{
    return sfp_decode_pose_reply_version(payload, n, SFP_VERSION, m);
}

sfp_status sfp_decode_pose_reply_version(const void *payload, size_t n, uint8_t version,
                                         sfp_pose_reply *m)
{
    memset(m, 0, sizeof *m);
    if (version < SFP_VERSION || version > SFP_VERSION_2)
        return SFP_BAD_VERSION;
    reader r = reader_of(payload, n);
    pose_reply_counts c;
    sfp_status s = walk_pose_reply(&r, version, m, NULL, &c);
    if (s != SFP_OK) {
        memset(m, 0, sizeof *m);
        return s;
    }
    block b = {0};
    int overflow = 0;
    size_t strokes_at = block_add(&b, m->n_strokes, sizeof *m->strokes, &overflow);
    size_t placed_at = block_add(&b, c.placed, sizeof(sfp_placed), &overflow);
    size_t fps_at = block_add(&b, m->n_features, 3 * sizeof(float), &overflow);
    size_t rig_at = block_add(&b, m->n_rig, sizeof(float), &overflow);
    size_t labels_at = block_add(&b, c.points, sizeof(int16_t), &overflow);
    if ((s = block_alloc(&b, overflow)) != SFP_OK) {
        memset(m, 0, sizeof *m);
        return s;
    }
    m->strokes = block_at(&b, strokes_at, m->n_strokes);
    m->fps = block_at(&b, fps_at, m->n_features);
    m->storage_ = b.base;
    pose_reply_fill fill = {block_at(&b, labels_at, c.points),
                            block_at(&b, placed_at, c.placed), block_at(&b, rig_at, m->n_rig)};
    r = reader_of(payload, n);
    return walk_pose_reply(&r, version, m, &fill, &c); /* valid: cannot fail */
}

void sfp_pose_reply_free(sfp_pose_reply *m)
{
    free(m->storage_);
    memset(m, 0, sizeof *m);
}

/* ---- SFP_MESH ---- */

void sfp_encode_mesh_request(sfp_buf *b, uint32_t request_id, const sfp_mesh_request *r)
{
    size_t f = sfp_frame_begin(b, SFP_MESH, request_id);
    put_sfp_str(b, r->character);
    put_sfp_str(b, r->pose);
    sfp_put_u8(b, r->mesh_format);
    sfp_frame_end(b, f);
}

sfp_status sfp_decode_mesh_request(const void *payload, size_t n, sfp_mesh_request *m)
{
    memset(m, 0, sizeof *m);
    reader r = reader_of(payload, n);
    TRY(get_str(&r, &m->character));
    TRY(get_str(&r, &m->pose));
    TRY(get_u8(&r, &m->mesh_format));
    if (m->mesh_format == SFP_MESH_NONE)
        return SFP_BAD_VALUE; /* asking for no mesh asks for nothing */
    TRY(check_mesh_format(m->mesh_format));
    return check_end(&r);
}

/* ---- SFP_MESH_REPLY ---- */

void sfp_encode_mesh_reply(sfp_buf *b, uint32_t request_id, const sfp_mesh_reply *r)
{
    size_t f = sfp_frame_begin(b, SFP_MESH_REPLY, request_id);
    sfp_put_u8(b, r->mesh_format);
    sfp_put_u32(b, r->n_vertices);
    sfp_put_u32(b, r->mesh_size);
    sfp_put_bytes(b, r->mesh, r->mesh_size);
    sfp_frame_end(b, f);
}

sfp_status sfp_decode_mesh_reply(const void *payload, size_t n, sfp_mesh_reply *m)
{
    memset(m, 0, sizeof *m);
    reader r = reader_of(payload, n);
    TRY(get_u8(&r, &m->mesh_format));
    TRY(check_mesh_format(m->mesh_format));
    TRY(get_u32(&r, &m->n_vertices));
    TRY(get_u32(&r, &m->mesh_size));
    TRY(check_mesh_size(m->mesh_format, m->mesh_size));
    if (m->mesh_format == SFP_MESH_RAW && m->mesh_size / 12 != m->n_vertices)
        return SFP_BAD_VALUE;
    TRY(take(&r, m->mesh_size, &m->mesh));
    if (m->mesh_size == 0)
        m->mesh = NULL;
    return check_end(&r);
}

/* ---- SFP_CHARACTERS ---- */

void sfp_encode_characters(sfp_buf *b, uint32_t request_id, const sfp_characters *r)
{
    size_t f = sfp_frame_begin(b, SFP_CHARACTERS, request_id);
    sfp_put_u16(b, r->n);
    for (uint16_t c = 0; c < r->n; c++) {
        const sfp_character *ch = &r->characters[c];
        put_sfp_str(b, ch->id);
        sfp_put_u32(b, ch->n_vertices);
        sfp_put_u32(b, ch->n_faces);
        sfp_put_u16(b, ch->n_features);
        for (uint16_t i = 0; i < ch->n_features; i++) {
            put_sfp_str(b, ch->features[i].id);
            put_sfp_str(b, ch->features[i].name);
            put_sfp_str(b, ch->features[i].group);
            sfp_put_u8(b, ch->features[i].flags);
        }
        sfp_put_u16(b, ch->n_poses);
        for (uint16_t i = 0; i < ch->n_poses; i++)
            put_sfp_str(b, ch->poses[i]);
    }
    sfp_frame_end(b, f);
}

/* Where the second walk puts the features and pose names (NULL on the first). */
typedef struct characters_fill {
    sfp_feature *features;
    sfp_str *poses;
} characters_fill;

typedef struct characters_counts {
    size_t features, poses;
} characters_counts;

static sfp_status walk_characters(reader *r, sfp_characters *m,
                                  const characters_fill *fill, characters_counts *c)
{
    TRY(get_u16(r, &m->n));
    TRY(check_count(r, m->n, 2 + 4 + 4 + 2 + 2)); /* empty id, no FPs, no poses */
    c->features = c->poses = 0;
    for (uint16_t k = 0; k < m->n; k++) {
        sfp_character ch = {0};
        TRY(get_str(r, &ch.id));
        TRY(get_u32(r, &ch.n_vertices));
        TRY(get_u32(r, &ch.n_faces));
        TRY(get_u16(r, &ch.n_features));
        TRY(check_count(r, ch.n_features, 3 * 2 + 1));
        if (fill && ch.n_features)
            ch.features = fill->features + c->features;
        for (uint16_t i = 0; i < ch.n_features; i++) {
            sfp_feature f;
            TRY(get_str(r, &f.id));
            TRY(get_str(r, &f.name));
            TRY(get_str(r, &f.group));
            TRY(get_u8(r, &f.flags));
            if (f.flags & ~(SFP_FP_SKETCHABLE | SFP_FP_BOUNDARY))
                return SFP_BAD_VALUE;
            if (ch.features)
                ch.features[i] = f;
        }
        TRY(get_u16(r, &ch.n_poses));
        TRY(check_count(r, ch.n_poses, 2));
        if (fill && ch.n_poses)
            ch.poses = fill->poses + c->poses;
        for (uint16_t i = 0; i < ch.n_poses; i++) {
            sfp_str name;
            TRY(get_str(r, &name));
            if (ch.poses)
                ch.poses[i] = name;
        }
        if (fill)
            m->characters[k] = ch;
        c->features += ch.n_features;
        c->poses += ch.n_poses;
    }
    return check_end(r);
}

sfp_status sfp_decode_characters(const void *payload, size_t n, sfp_characters *m)
{
    memset(m, 0, sizeof *m);
    reader r = reader_of(payload, n);
    characters_counts c;
    sfp_status s = walk_characters(&r, m, NULL, &c);
    if (s != SFP_OK) {
        memset(m, 0, sizeof *m);
        return s;
    }
    block b = {0};
    int overflow = 0;
    size_t chars_at = block_add(&b, m->n, sizeof *m->characters, &overflow);
    size_t features_at = block_add(&b, c.features, sizeof(sfp_feature), &overflow);
    size_t poses_at = block_add(&b, c.poses, sizeof(sfp_str), &overflow);
    if ((s = block_alloc(&b, overflow)) != SFP_OK) {
        memset(m, 0, sizeof *m);
        return s;
    }
    m->characters = block_at(&b, chars_at, m->n);
    m->storage_ = b.base;
    characters_fill fill = {block_at(&b, features_at, c.features),
                            block_at(&b, poses_at, c.poses)};
    r = reader_of(payload, n);
    return walk_characters(&r, m, &fill, &c); /* valid: cannot fail */
}

void sfp_characters_free(sfp_characters *m)
{
    free(m->storage_);
    memset(m, 0, sizeof *m);
}
