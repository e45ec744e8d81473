// Draco shim, pose stream: a pose's positions only, as a Draco point cloud
// in the decoded base mesh's point order (draco_codec.h says why), from
// Draco's encoder or from a template of its raw frames. Nothing of Draco (or
// C++ exceptions) crosses this file's boundary.
#include "draco_codec.h"
#include "draco_internal.h"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/point_cloud/point_cloud.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <vector>

struct sf_draco_stream {
    draco::PointCloud cloud;
    draco::PointAttribute *positions = nullptr;
    draco::Encoder fixed;    // quantised on the character's padded bounding box
    draco::Encoder own;      // a pose outside it: its own bounding box
    draco::Encoder raw;      // the fixed grid without prediction or entropy coder
    draco::EncoderBuffer buffer;
    std::vector<int> order;  // order[j]: our vertex that decoded point j is
    float box_min[3] = {0, 0, 0};
    float box_range = 0;
    int n_vertices = 0;
    sf_draco_opts opts = {};
    // The raw encoder's frame: everything but the values is the same for
    // every pose, so sf_draco_stream_encode_raw writes it here as prefix,
    // value width, the quantised values, suffix (see stream_template).
    bool templated = false;
    float inverse_step = 0;  // Draco's Quantizer: max_quantized_value / range
    std::vector<unsigned char> prefix, suffix, frame;
    std::vector<uint32_t> symbols;
};

// Decoded point j → our vertex: the vertex indices themselves, encoded as
// integer positions by an encoder of the same connectivity method and speed
// (the traversal's numbering depends on nothing else), come back exactly at
// 20 bits (a step of 0.001 over a range of 1023).
static bool decoded_order(const sf_character *c, const sf_draco_opts *o, std::vector<int> *order,
                          std::vector<int> *triangles, sf_error *err)
{
    sf_draco_opts probe = *o;
    probe.position_bits = 20;
    probe.draco_writer = 1; // one encode: not worth a template
    std::unique_ptr<sf_draco_encoder, void (*)(sf_draco_encoder *)> e(
        sf_draco_encoder_new(c, &probe, err), sf_draco_encoder_free);
    if (!e)
        return false;
    std::vector<double> ids(3 * static_cast<size_t>(c->n_vertices));
    for (int v = 0; v < c->n_vertices; v++) {
        ids[3 * v] = v & 1023;
        ids[3 * v + 1] = (v >> 10) & 1023;
        ids[3 * v + 2] = v >> 20;
    }
    const unsigned char *data;
    size_t size;
    if (sf_draco_encode(e.get(), ids.data(), &data, &size, err) != SF_OK)
        return false;
    int nv, nt, *tri;
    float *pos;
    if (sf_draco_decode(data, size, &nv, &pos, &nt, &tri, err) != SF_OK)
        return false;
    bool ok = true;
    order->resize(nv);
    for (int j = 0; j < nv && ok; j++) {
        long v = std::lround(pos[3 * j]) + 1024 * std::lround(pos[3 * j + 1]) +
                 1048576 * std::lround(pos[3 * j + 2]);
        ok = v >= 0 && v < c->n_vertices;
        (*order)[j] = static_cast<int>(v);
    }
    triangles->assign(tri, tri + 3 * nt);
    std::free(pos);
    std::free(tri);
    if (!ok)
        sf_fail(err, SF_ERR_INVALID, "Draco stream: the decoded point order is not a vertex order");
    return ok;
}

// The fact the stream rests on, checked on the neutral with the real
// options: same triangles as the probe, and point j within half a
// quantisation step (plus float rounding) of vertex order[j].
static bool order_holds(const sf_character *c, const double *neutral, const sf_draco_opts *o,
                        const std::vector<int> &order, const std::vector<int> &triangles,
                        sf_error *err)
{
    sf_draco_opts plain = *o;
    plain.draco_writer = 1; // one encode, and a template's bytes are Draco's anyway
    std::unique_ptr<sf_draco_encoder, void (*)(sf_draco_encoder *)> e(
        sf_draco_encoder_new(c, &plain, err), sf_draco_encoder_free);
    if (!e)
        return false;
    const unsigned char *data;
    size_t size;
    if (sf_draco_encode(e.get(), neutral, &data, &size, err) != SF_OK)
        return false;
    int nv, nt, *tri;
    float *pos;
    if (sf_draco_decode(data, size, &nv, &pos, &nt, &tri, err) != SF_OK)
        return false;
    double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
    sf_draco_box_grow(neutral, static_cast<size_t>(c->n_vertices), lo, hi);
    double range = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    double tol = 0.5 * range / ((1 << o->position_bits) - 1) + 1e-5 * (range + 1);
    bool ok = nv == static_cast<int>(order.size()) && 3 * static_cast<size_t>(nt) == triangles.size() &&
              std::equal(triangles.begin(), triangles.end(), tri);
    for (int j = 0; ok && j < nv; j++)
        for (int k = 0; k < 3; k++)
            ok = ok && std::fabs(pos[3 * j + k] - neutral[3 * order[j] + k]) <= tol;
    std::free(pos);
    std::free(tri);
    if (!ok)
        sf_fail(err, SF_ERR_INVALID,
                "Draco stream: the mesh encoder's point order differs from the probe's");
    return ok;
}

// Coordinate k of a point is off the fixed grid (or not finite).
static inline int off_grid(const sf_draco_stream *s, int k, float p)
{
    return !(p >= s->box_min[k]) | !(p <= s->box_min[k] + s->box_range);
}

// The fixed grid's values as Draco's sequential integer encoder stores them
// without prediction (PREDICTION_NONE): quantised like draco::Quantizer
// (x - min, times max/range, floor(+0.5), here a truncation as the value is
// >= 0 inside the box), then zig-zag symbols (2q for q >= 0). False if a
// point is outside the box (or not finite). *or_all: every symbol OR'd.
static bool stream_symbols(sf_draco_stream *s, const double *vertices, uint32_t *or_all)
{
    const float *lo = s->box_min;
    const float inv = s->inverse_step;
    const float top = static_cast<float>((1u << s->opts.position_bits) - 1);
    const int *order = s->order.data();
    const size_t n = s->order.size();
    uint32_t *out = s->symbols.data(), any = 0;
    int outside = 0;
    for (size_t j = 0; j < n; j++) {
        const double *v = vertices + 3 * static_cast<size_t>(order[j]);
        for (int k = 0; k < 3; k++) {
            float p = static_cast<float>(v[k]);
            outside |= off_grid(s, k, p);
            // Clamped so that a point outside the box (or NaN) converts
            // defined; the frame is not written from it then anyway.
            float x = std::fmin(std::fmax((p - lo[k]) * inv, 0.0f), top);
            uint32_t q = static_cast<uint32_t>(static_cast<int32_t>(x + 0.5f));
            out[3 * j + k] = q << 1;
            any |= q << 1;
        }
    }
    *or_all = any;
    return !outside;
}

// A frame from the template: Draco stores each value in the fewest bytes
// that hold the largest (1 + msb / 8), little-endian.
static void stream_write(sf_draco_stream *s, uint32_t or_all)
{
    int width = 1;
    while (width < 4 && (or_all >> (8 * width)))
        width++;
    const size_t n = s->symbols.size();
    s->frame.resize(s->prefix.size() + 1 + n * width + s->suffix.size());
    unsigned char *w = std::copy(s->prefix.begin(), s->prefix.end(), s->frame.begin()) - s->frame.begin() +
                       s->frame.data();
    *w++ = static_cast<unsigned char>(width);
    const uint32_t *sym = s->symbols.data();
    if (width == 2)
        for (size_t i = 0; i < n; i++, w += 2)
            w[0] = static_cast<unsigned char>(sym[i]), w[1] = static_cast<unsigned char>(sym[i] >> 8);
    else
        for (size_t i = 0; i < n; i++)
            for (int b = 0; b < width; b++)
                *w++ = static_cast<unsigned char>(sym[i] >> (8 * b));
    std::copy(s->suffix.begin(), s->suffix.end(), w);
}

// Draco's own frame for points (our vertex order), through one of s's
// encoders; s->buffer holds it.
static draco::Status draco_frame(sf_draco_stream *s, const double *vertices, draco::Encoder *enc)
{
    float *out = reinterpret_cast<float *>(s->positions->GetAddress(draco::AttributeValueIndex(0)));
    for (size_t j = 0; j < s->order.size(); j++)
        for (int k = 0; k < 3; k++)
            out[3 * j + k] = static_cast<float>(vertices[3 * static_cast<size_t>(s->order[j]) + k]);
    s->buffer.Clear();
    return enc->EncodePointCloudToBuffer(s->cloud, &s->buffer);
}

// Learn the template from Draco's own frame (the raw encoder) of a probe
// inside the box, then hold it to Draco byte for byte on a second probe
// spread over the whole box. If Draco's layout ever differs (another
// libdraco), sf_draco_stream_encode_raw gives Draco's entropy-coded frames.
static void stream_template(sf_draco_stream *s)
{
    s->templated = false;
    const size_t n = s->order.size();
    if (n == 0)
        return;
    s->inverse_step = static_cast<float>((1u << s->opts.position_bits) - 1) / s->box_range;
    s->symbols.resize(3 * n);
    std::vector<double> probe(3 * static_cast<size_t>(s->n_vertices));
    for (int pass = 0; pass < 2; pass++) {
        for (size_t i = 0; i < probe.size(); i++) { // pass 0: a band; 1: corner to corner
            double t = pass == 0 ? 0.25 + 0.5 * ((i * 7919) % 1000) / 1000.0
                                 : static_cast<double>((i * 104729) % 100003) / 100002.0;
            probe[i] = s->box_min[i % 3] + t * s->box_range;
        }
        uint32_t or_all;
        if (!stream_symbols(s, probe.data(), &or_all) || !draco_frame(s, probe.data(), &s->raw).ok())
            return;
        const unsigned char *d = reinterpret_cast<const unsigned char *>(s->buffer.data());
        const size_t size = s->buffer.size();
        if (pass == 0) {
            int width = 1;
            while (width < 4 && (or_all >> (8 * width)))
                width++;
            size_t body = n * 3 * width; // the values: the frame's only varying part
            s->prefix.clear();
            s->suffix.clear();
            s->frame.clear();
            for (size_t at = 1; at + body <= size; at++) // at: the first value byte
                if (d[at - 1] == width) {
                    s->prefix.assign(d, d + at - 1);
                    s->suffix.assign(d + at + body, d + size);
                    stream_write(s, or_all);
                    if (s->frame.size() == size && std::equal(s->frame.begin(), s->frame.end(), d))
                        break;
                    s->frame.clear();
                }
            if (s->frame.empty())
                return;
        } else {
            stream_write(s, or_all);
            s->templated = s->frame.size() == size && std::equal(s->frame.begin(), s->frame.end(), d);
        }
    }
}

// The point cloud and its two encoders, once s->order is known; the
// template learnt, or copied from like (a clone for another thread).
static bool stream_setup(sf_draco_stream *s, int n_vertices, const float box_min[3], float range,
                         const sf_draco_opts *o, const sf_draco_stream *like, sf_error *err)
{
    s->n_vertices = n_vertices;
    s->opts = *o;
    int n = static_cast<int>(s->order.size());
    if (!(s->positions = sf_draco_add_positions(&s->cloud, n, err)))
        return false;
    std::copy(box_min, box_min + 3, s->box_min);
    s->box_range = range;
    for (draco::Encoder *enc : {&s->fixed, &s->own}) {
        enc->SetSpeedOptions(o->speed, o->speed);
        enc->SetEncodingMethod(draco::POINT_CLOUD_SEQUENTIAL_ENCODING);
    }
    s->fixed.SetAttributeExplicitQuantization(draco::GeometryAttribute::POSITION, o->position_bits,
                                              3, s->box_min, s->box_range);
    s->own.SetAttributeQuantization(draco::GeometryAttribute::POSITION, o->position_bits);
    if (!o->stream_entropy) {
        // Quantised values stored as they are: no prediction, no entropy
        // coder (75 % more bytes, a twentieth of the time; still a stock
        // Draco point cloud), written from a template (stream_template).
        s->raw.SetEncodingMethod(draco::POINT_CLOUD_SEQUENTIAL_ENCODING);
        s->raw.SetAttributeExplicitQuantization(draco::GeometryAttribute::POSITION, o->position_bits,
                                                3, s->box_min, s->box_range);
        s->raw.SetAttributePredictionScheme(draco::GeometryAttribute::POSITION, draco::PREDICTION_NONE);
        s->raw.options().SetGlobalBool("use_built_in_attribute_compression", false);
        if (!like) {
            stream_template(s);
        } else {
            s->templated = like->templated;
            s->inverse_step = like->inverse_step;
            s->prefix = like->prefix;
            s->suffix = like->suffix;
            s->symbols.resize(like->symbols.size());
        }
    }
    return true;
}

extern "C" void sf_draco_box_grow(const double *points, size_t n, double lo[3], double hi[3])
{
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            lo[k] = std::min(lo[k], points[3 * i + k]);
            hi[k] = std::max(hi[k], points[3 * i + k]);
        }
}

extern "C" sf_draco_stream *sf_draco_stream_new(const sf_character *c, const double *neutral,
                                                const double lo[3], const double hi[3],
                                                const sf_draco_opts *o, sf_error *err)
{
    if (!sf_draco_opts_valid(o, err))
        return nullptr;
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_draco_stream * {
        std::unique_ptr<sf_draco_stream> s(new sf_draco_stream);
        std::vector<int> triangles;
        if (!decoded_order(c, o, &s->order, &triangles, err) ||
            !order_holds(c, neutral, o, s->order, triangles, err))
            return nullptr;
        // The grid: the box, padded by 10 % of its largest extent on each
        // side for poses beyond the examples.
        if (!(lo[0] <= hi[0] && lo[1] <= hi[1] && lo[2] <= hi[2])) {
            sf_fail(err, SF_ERR_INVALID, "Draco stream: an empty or non-finite box");
            return nullptr;
        }
        double range = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
        float box_min[3];
        for (int k = 0; k < 3; k++)
            box_min[k] = static_cast<float>(lo[k] - 0.1 * range);
        if (!stream_setup(s.get(), c->n_vertices, box_min, static_cast<float>(1.2 * range), o, nullptr,
                          err))
            return nullptr;
        return s.release();
    });
}

extern "C" sf_code sf_draco_stream_encode(sf_draco_stream *s, const double *vertices,
                                          const unsigned char **data, size_t *size, sf_error *err)
{
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_code {
        int outside = 0;
        for (int v : s->order)
            for (int k = 0; k < 3; k++)
                outside |= off_grid(s, k, static_cast<float>(vertices[3 * static_cast<size_t>(v) + k]));
        draco::Status st = draco_frame(s, vertices, outside ? &s->own : &s->fixed);
        if (!st.ok())
            return sf_fail(err, SF_ERR_INVALID, "Draco: %s", st.error_msg());
        *data = reinterpret_cast<const unsigned char *>(s->buffer.data());
        *size = s->buffer.size();
        return SF_OK;
    });
}

extern "C" sf_code sf_draco_stream_encode_raw(sf_draco_stream *s, const double *vertices,
                                              const unsigned char **data, size_t *size,
                                              sf_error *err)
{
    uint32_t or_all = 0;
    if (!s->templated || !stream_symbols(s, vertices, &or_all))
        return sf_draco_stream_encode(s, vertices, data, size, err);
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_code {
        stream_write(s, or_all);
        *data = s->frame.data();
        *size = s->frame.size();
        return SF_OK;
    });
}

extern "C" sf_draco_stream *sf_draco_stream_clone(const sf_draco_stream *from, sf_error *err)
{
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_draco_stream * {
        std::unique_ptr<sf_draco_stream> s(new sf_draco_stream);
        s->order = from->order;
        if (!stream_setup(s.get(), from->n_vertices, from->box_min, from->box_range, &from->opts, from,
                          err))
            return nullptr;
        return s.release();
    });
}

extern "C" int sf_draco_stream_points(const sf_draco_stream *s)
{
    return static_cast<int>(s->order.size());
}

extern "C" int sf_draco_stream_templated(const sf_draco_stream *s)
{
    return s->templated;
}

extern "C" const int *sf_draco_stream_order(const sf_draco_stream *s)
{
    return s->order.data();
}

extern "C" void sf_draco_stream_free(sf_draco_stream *s)
{
    delete s;
}

extern "C" sf_code sf_draco_decode_points(const unsigned char *data, size_t size, int *n_points,
                                          float **positions, sf_error *err)
{
    *positions = nullptr;
    sf_code rc = sf_draco_guarded(err, SF_ERR_FORMAT, [&]() -> sf_code {
        draco::DecoderBuffer buf;
        buf.Init(reinterpret_cast<const char *>(data), size);
        draco::Decoder decoder;
        auto result = decoder.DecodePointCloudFromBuffer(&buf);
        if (!result.ok())
            return sf_fail(err, SF_ERR_FORMAT, "Draco: %s", result.status().error_msg());
        const draco::PointCloud &pc = *result.value();
        const draco::PointAttribute *pa = pc.GetNamedAttribute(draco::GeometryAttribute::POSITION);
        if (!pa || pa->num_components() != 3)
            return sf_fail(err, SF_ERR_FORMAT, "Draco: no 3-D position attribute");
        *n_points = static_cast<int>(pc.num_points());
        *positions = static_cast<float *>(std::malloc(sizeof(float) * 3 * (*n_points + 1)));
        if (!*positions)
            return sf_fail(err, SF_ERR_NOMEM, "Draco: out of memory");
        for (draco::PointIndex i(0); i < pc.num_points(); ++i)
            pa->GetMappedValue(i, *positions + 3 * i.value());
        return SF_OK;
    });
    if (rc != SF_OK) { // nothing for the caller to free on any failure
        std::free(*positions);
        *positions = nullptr;
    }
    return rc;
}
