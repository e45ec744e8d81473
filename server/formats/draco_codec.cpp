// Draco shim: mesh encoding and decoding for the C code. Nothing of Draco (or
// C++ exceptions) crosses this file's boundary.
#include "draco_codec.h"
#include "draco_mesh_template.h"

#include <draco/attributes/attribute_quantization_transform.h>
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/core/quantization_utils.h>
#include <draco/mesh/mesh.h>
#include <draco/point_cloud/point_cloud.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <vector>

struct sf_draco_encoder {
    draco::Mesh mesh;
    draco::PointAttribute *positions = nullptr;
    draco::Encoder encoder;
    draco::EncoderBuffer buffer;
    int n_vertices = 0;
    int position_bits = 0;
    sf_draco_opts opts = {};
    bool encoded = false;   // positions hold a pose
    std::vector<int> used;  // the vertices some face references: those a decoder sees
    sf_mesh_writer writer;  // Draco's bytes without Draco's per-pose work, if learnt
};

// n points with a float32 xyz position attribute each (a mesh's vertices or
// the stream's point cloud); NULL, with err set, if Draco cannot add it.
static draco::PointAttribute *add_positions(draco::PointCloud *pc, int n, sf_error *err)
{
    pc->set_num_points(n);
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
            sizeof(float) * 3, 0);
    int id = pc->AddAttribute(ga, true, n);
    if (id < 0) {
        sf_fail(err, SF_ERR_NOMEM, "Draco: cannot add the position attribute");
        return nullptr;
    }
    return pc->attribute(id);
}

// The point set, its position attribute and Draco's encoder for o; the
// faces are the caller's to add.
static bool encoder_setup(sf_draco_encoder *e, int n_vertices, const sf_draco_opts *o, sf_error *err)
{
    e->n_vertices = n_vertices;
    e->position_bits = o->position_bits;
    e->opts = *o;
    if (!(e->positions = add_positions(&e->mesh, n_vertices, err)))
        return false;
    e->encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, o->position_bits);
    e->encoder.SetSpeedOptions(o->speed, o->speed);
    e->encoder.SetEncodingMethod(o->sequential ? draco::MESH_SEQUENTIAL_ENCODING
                                               : draco::MESH_EDGEBREAKER_ENCODING);
    return true;
}

extern "C" sf_draco_encoder *sf_draco_encoder_new(const sf_character *c, const sf_draco_opts *o,
                                                  sf_error *err)
{
    if (o->position_bits < 1 || o->position_bits > 30 || o->speed < 0 || o->speed > 10) {
        sf_fail(err, SF_ERR_INVALID, "Draco: position bits must be 1-30 and speed 0-10");
        return nullptr;
    }
    try {
        std::unique_ptr<sf_draco_encoder> e(new sf_draco_encoder);
        if (!encoder_setup(e.get(), c->n_vertices, o, err))
            return nullptr;
        std::vector<bool> seen(c->n_vertices);
        for (int f = 0; f < c->n_faces; f++) {
            const int *v = c->face_vertices + c->face_start[f];
            int n = c->face_start[f + 1] - c->face_start[f];
            for (int k = 0; k < n; k++)
                if (!seen[v[k]]) {
                    seen[v[k]] = true;
                    e->used.push_back(v[k]);
                }
            for (int k = 1; k + 1 < n; k++) // fan: the quads become two triangles
                e->mesh.AddFace({draco::PointIndex(v[0]), draco::PointIndex(v[k]),
                                 draco::PointIndex(v[k + 1])});
        }
        if (!o->draco_writer)
            e->writer.t = sf_mesh_template_learn(c, *o, e->mesh, e->positions, e->encoder);
        return e.release();
    } catch (const std::exception &ex) {
        sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
    return nullptr;
}

extern "C" sf_draco_encoder *sf_draco_encoder_clone(const sf_draco_encoder *from, sf_error *err)
{
    try {
        std::unique_ptr<sf_draco_encoder> e(new sf_draco_encoder);
        if (!encoder_setup(e.get(), from->n_vertices, &from->opts, err))
            return nullptr;
        for (draco::FaceIndex f(0); f < from->mesh.num_faces(); ++f)
            e->mesh.AddFace(from->mesh.face(f));
        e->used = from->used;
        e->writer.t = from->writer.t; // immutable: shared, not copied
        return e.release();
    } catch (const std::exception &ex) {
        sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
    return nullptr;
}

extern "C" sf_code sf_draco_encode(sf_draco_encoder *e, const double *vertices,
                                   const unsigned char **data, size_t *size, sf_error *err)
{
    try {
        // Straight into the attribute's buffer (floats, 3 per vertex).
        float *out = reinterpret_cast<float *>(e->positions->GetAddress(draco::AttributeValueIndex(0)));
        for (size_t i = 0; i < 3 * static_cast<size_t>(e->n_vertices); i++)
            out[i] = static_cast<float>(vertices[i]);
        if (!sf_mesh_template_write(e->writer, out, &e->buffer)) {
            if (!sf_draco_positions_encodable(out, e->n_vertices))
                return sf_fail(err, SF_ERR_INVALID,
                               "Draco: a position is not finite, or they span more than a float holds");
            e->buffer.Clear();
            draco::Status s = e->encoder.EncodeMeshToBuffer(e->mesh, &e->buffer);
            if (!s.ok())
                return sf_fail(err, SF_ERR_INVALID, "Draco: %s", s.error_msg());
        }
        *data = reinterpret_cast<const unsigned char *>(e->buffer.data());
        *size = e->buffer.size();
        e->encoded = true;
        return SF_OK;
    } catch (const std::exception &ex) {
        return sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
}

extern "C" int sf_draco_templated(const sf_draco_encoder *e)
{
    return e->writer.t != nullptr;
}

extern "C" void sf_draco_encoder_free(sf_draco_encoder *e)
{
    delete e;
}

extern "C" int sf_draco_position_id(const sf_draco_encoder *e)
{
    return static_cast<int>(e->positions->unique_id());
}

// The encoder's quantisation replayed with Draco's own classes: the grid
// (min corner, cubic range) comes from every value of the attribute, each
// coordinate becomes round((x - min)/step), and the decoder returns
// k·step + min in float, as here.
extern "C" sf_code sf_draco_decoded_bounds(const sf_draco_encoder *e, float min[3], float max[3],
                                           sf_error *err)
{
    if (!e->encoded || e->used.empty())
        return sf_fail(err, SF_ERR_INVALID, "Draco: no pose encoded yet, or no faces");
    try {
        draco::AttributeQuantizationTransform grid;
        if (!grid.ComputeParameters(*e->positions, e->position_bits))
            return sf_fail(err, SF_ERR_INVALID, "Draco: positions are not finite");
        const int32_t top = static_cast<int32_t>((1u << e->position_bits) - 1);
        draco::Quantizer quantizer;
        quantizer.Init(grid.range(), top);
        draco::Dequantizer dequantizer;
        if (!dequantizer.Init(grid.range(), top))
            return sf_fail(err, SF_ERR_INVALID, "Draco: empty quantisation range");
        int32_t lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX}, hi[3] = {INT32_MIN, INT32_MIN, INT32_MIN};
        for (int v : e->used) {
            float p[3];
            e->positions->GetValue(draco::AttributeValueIndex(v), p);
            for (int j = 0; j < 3; j++) {
                int32_t k = quantizer.QuantizeFloat(p[j] - grid.min_value(j));
                lo[j] = std::min(lo[j], k);
                hi[j] = std::max(hi[j], k);
            }
        }
        for (int j = 0; j < 3; j++) {
            min[j] = dequantizer.DequantizeFloat(lo[j]) + grid.min_value(j);
            max[j] = dequantizer.DequantizeFloat(hi[j]) + grid.min_value(j);
        }
        return SF_OK;
    } catch (const std::exception &ex) {
        return sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
}

extern "C" sf_code sf_draco_decode(const unsigned char *data, size_t size, int *n_vertices,
                                   float **positions, int *n_triangles, int **triangles,
                                   sf_error *err)
{
    *positions = nullptr;
    *triangles = nullptr;
    try {
        draco::DecoderBuffer buf;
        buf.Init(reinterpret_cast<const char *>(data), size);
        draco::Decoder decoder;
        auto result = decoder.DecodeMeshFromBuffer(&buf);
        if (!result.ok())
            return sf_fail(err, SF_ERR_FORMAT, "Draco: %s", result.status().error_msg());
        const draco::Mesh &m = *result.value();
        const draco::PointAttribute *pa = m.GetNamedAttribute(draco::GeometryAttribute::POSITION);
        if (!pa || pa->num_components() != 3)
            return sf_fail(err, SF_ERR_FORMAT, "Draco: no 3-D position attribute");
        *n_vertices = static_cast<int>(m.num_points());
        *n_triangles = static_cast<int>(m.num_faces());
        *positions = static_cast<float *>(std::malloc(sizeof(float) * 3 * (*n_vertices + 1)));
        *triangles = static_cast<int *>(std::malloc(sizeof(int) * 3 * (*n_triangles + 1)));
        if (!*positions || !*triangles) {
            std::free(*positions);
            std::free(*triangles);
            *positions = nullptr;
            *triangles = nullptr;
            return sf_fail(err, SF_ERR_NOMEM, "Draco: out of memory");
        }
        for (draco::PointIndex i(0); i < m.num_points(); ++i)
            pa->GetMappedValue(i, *positions + 3 * i.value());
        for (draco::FaceIndex f(0); f < m.num_faces(); ++f)
            for (int k = 0; k < 3; k++)
                (*triangles)[3 * f.value() + k] = static_cast<int>(m.face(f)[k].value());
        return SF_OK;
    } catch (const std::exception &ex) {
        std::free(*positions);
        std::free(*triangles);
        *positions = nullptr;
        *triangles = nullptr;
        return sf_fail(err, SF_ERR_FORMAT, "Draco: %s", ex.what());
    }
}

// ---- pose stream: positions only, in the decoded base mesh's point order ----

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
    if (!(s->positions = add_positions(&s->cloud, n, err)))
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
    if (o->position_bits < 1 || o->position_bits > 30 || o->speed < 0 || o->speed > 10) {
        sf_fail(err, SF_ERR_INVALID, "Draco: position bits must be 1-30 and speed 0-10");
        return nullptr;
    }
    try {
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
    } catch (const std::exception &ex) {
        sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
    return nullptr;
}

extern "C" sf_code sf_draco_stream_encode(sf_draco_stream *s, const double *vertices,
                                          const unsigned char **data, size_t *size, sf_error *err)
{
    try {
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
    } catch (const std::exception &ex) {
        return sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
}

extern "C" sf_code sf_draco_stream_encode_raw(sf_draco_stream *s, const double *vertices,
                                              const unsigned char **data, size_t *size,
                                              sf_error *err)
{
    uint32_t or_all = 0;
    if (!s->templated || !stream_symbols(s, vertices, &or_all))
        return sf_draco_stream_encode(s, vertices, data, size, err);
    try {
        stream_write(s, or_all);
    } catch (const std::exception &ex) {
        return sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
    *data = s->frame.data();
    *size = s->frame.size();
    return SF_OK;
}

extern "C" sf_draco_stream *sf_draco_stream_clone(const sf_draco_stream *from, sf_error *err)
{
    try {
        std::unique_ptr<sf_draco_stream> s(new sf_draco_stream);
        s->order = from->order;
        if (!stream_setup(s.get(), from->n_vertices, from->box_min, from->box_range, &from->opts, from,
                          err))
            return nullptr;
        return s.release();
    } catch (const std::exception &ex) {
        sf_fail(err, SF_ERR_NOMEM, "Draco: %s", ex.what());
    }
    return nullptr;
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
    try {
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
    } catch (const std::exception &ex) {
        std::free(*positions);
        *positions = nullptr;
        return sf_fail(err, SF_ERR_FORMAT, "Draco: %s", ex.what());
    }
}
