// The templated mesh writer: Draco's own bytes for a pose, without Draco's
// per-pose work on the connectivity (corner table, traversal, attribute
// sequencing: ~4 of its ~5 ms at 9409 vertices).
//
// Draco 1.5.5's mesh bitstream (edgebreaker or sequential connectivity, one
// quantised position attribute, parallelogram or delta prediction with the
// wrap transform) is, read off its encoder:
//   [header, connectivity, attribute headers, prediction method, transform
//    type, 1 = "compressed"]                            fixed by connectivity
//   [draco::EncodeSymbols of the corrections]           per pose
//   [int32 min, max of the quantised values]            wrap transform
//   [float min[3], float range, uint8 bits]             quantisation
// (sequential_integer_attribute_encoder.cc, prediction_scheme_wrap_encoding_
// transform.h, attribute_quantization_transform.cc). Data entry p (the
// encoder's attribute traversal order: not the decoded points' order) is
// corrected against one fixed predictor: next + prev - opp of one triangle
// pair, or entry p - 1 (delta), entry 0 against 0
// (mesh_prediction_scheme_parallelogram_encoder.h) - which one depends on
// the traversal, never on the positions. So the template learns, once: the
// entry order, the prefix and each entry's predictor, the last by
// decoding Draco's corrections of probe poses (draco::DecodeSymbols) and
// keeping, per entry, the one candidate among the triangles around it (and
// p - 1) that reproduces them all. It is then held to Draco byte for byte on
// more poses; any difference, ambiguity or unmatched entry: no template.
#include "draco_mesh_template.h"

#include <draco/compression/decode.h>
#include <draco/compression/entropy/symbol_decoding.h>
#include <draco/compression/entropy/symbol_encoding.h>
#include <draco/core/bit_utils.h>
#include <draco/core/decoder_buffer.h>
#include <draco/core/options.h>
#include <draco/core/quantization_utils.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

namespace {

// The 25 per-pose bytes after the corrections.
constexpr size_t kSuffixBytes = 2 * 4 + 3 * 4 + 4 + 1;

// A predictor: a + b - o of earlier entries (a = b = o = p - 1 is delta);
// entry 0 has none (predicted 0).
struct Predictor {
    int32_t a, b, o;
    bool operator==(const Predictor &x) const { return a == x.a && b == x.b && o == x.o; }
};

} // namespace

struct sf_mesh_template {
    sf_draco_opts opts{};
    int n_vertices = 0;
    std::vector<int> order;          // data entry p is our vertex order[p]
    std::vector<Predictor> predict;  // per entry; predict[0] unused
    std::vector<unsigned char> prefix;
    draco::Options symbol_options;   // what Draco passes to EncodeSymbols
};

namespace {

// Draco's quantisation grid (AttributeQuantizationTransform::ComputeParameters
// over every value of the attribute, used by a face or not): per-axis
// minimum, the largest extent as the cubic range (1 if it is 0).
struct Grid {
    float min[3];
    float range;
};

bool grid_of(const float *pos, int n, Grid *g)
{
    float lo[3] = {pos[0], pos[1], pos[2]}, hi[3] = {pos[0], pos[1], pos[2]};
    bool finite = true;
    for (int i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) {
            float x = pos[3 * i + c];
            finite = finite && std::isfinite(x);
            if (lo[c] > x)
                lo[c] = x;
            if (hi[c] < x)
                hi[c] = x;
        }
    if (!finite) // Draco's own handling of these is not ours to copy
        return false;
    g->range = 0.f;
    for (int c = 0; c < 3; c++) {
        g->min[c] = lo[c];
        const float dif = hi[c] - lo[c];
        if (dif > g->range)
            g->range = dif;
    }
    if (g->range == 0.f)
        g->range = 1.f;
    // An extent beyond float (e.g. -3e38 to 3e38) would quantise through
    // inf * 0: Draco's encoder takes such a pose.
    return std::isfinite(g->range);
}

// The wrap transform's bounds over every quantised value (InitCorrectionBounds).
struct Wrap {
    int32_t min, max, max_dif, min_corr, max_corr;
};

Wrap wrap_of(const int32_t *q, size_t n)
{
    Wrap w;
    w.min = w.max = q[0];
    for (size_t i = 1; i < n; i++) {
        w.min = std::min(w.min, q[i]);
        w.max = std::max(w.max, q[i]);
    }
    w.max_dif = 1 + (w.max - w.min); // bits <= 30: no overflow
    w.max_corr = w.max_dif / 2;
    w.min_corr = -w.max_corr;
    if ((w.max_dif & 1) == 0)
        w.max_corr -= 1;
    return w;
}

// One correction as Draco's symbol: the prediction cast to int32 (as Draco
// casts its int64 sum) and clamped to the values' bounds, the difference
// wrapped into them, then zig-zag (ConvertSignedIntToSymbol).
inline uint32_t symbol(const Wrap &w, int32_t value, int64_t prediction)
{
    int32_t p = static_cast<int32_t>(prediction);
    p = p > w.max ? w.max : (p < w.min ? w.min : p);
    int32_t corr = value - p;
    if (corr < w.min_corr)
        corr += w.max_dif;
    else if (corr > w.max_corr)
        corr -= w.max_dif;
    return draco::ConvertSignedIntToSymbol(corr);
}

// Entries' quantised values as draco::Quantizer gives them: x - min and
// times max_quantized_value / range in float, floor(+ 0.5f). x >= min, so
// the sum is >= 0.5 and a truncation is that floor (without a libm call per
// value; the set-up check compares the bytes anyway).
void quantise(const sf_mesh_template &t, const float *pos, const Grid &g, int32_t *q)
{
    const float inverse_delta =
        static_cast<float>(static_cast<int32_t>((1u << t.opts.position_bits) - 1)) / g.range;
    const size_t n = t.order.size();
    const int *order = t.order.data();
    for (size_t p = 0; p < n; p++) {
        const float *v = pos + 3 * static_cast<size_t>(order[p]);
        for (int c = 0; c < 3; c++) {
            float x = (v[c] - g.min[c]) * inverse_delta;
            q[3 * p + c] = static_cast<int32_t>(x + 0.5f);
        }
    }
}

void corrections(const sf_mesh_template &t, const int32_t *q, const Wrap &w, uint32_t *sym)
{
    const size_t n = t.order.size();
    for (int c = 0; c < 3; c++)
        sym[c] = symbol(w, q[c], 0);
    const Predictor *pr = t.predict.data();
    for (size_t p = 1; p < n; p++) {
        const int32_t *a = q + 3 * pr[p].a, *b = q + 3 * pr[p].b, *o = q + 3 * pr[p].o;
        for (int c = 0; c < 3; c++)
            sym[3 * p + c] = symbol(w, q[3 * p + c],
                                    static_cast<int64_t>(a[c]) + b[c] - static_cast<int64_t>(o[c]));
    }
}

bool write(const sf_mesh_template &t, const float *pos, std::vector<int32_t> *q,
           std::vector<uint32_t> *sym, draco::EncoderBuffer *out)
{
    Grid g;
    if (!grid_of(pos, t.n_vertices, &g))
        return false;
    const size_t n = t.order.size();
    q->resize(3 * n);
    sym->resize(3 * n);
    quantise(t, pos, g, q->data());
    const Wrap w = wrap_of(q->data(), q->size());
    corrections(t, q->data(), w, sym->data());
    out->Clear();
    out->Encode(t.prefix.data(), t.prefix.size());
    if (!draco::EncodeSymbols(sym->data(), static_cast<int>(3 * n), 3, &t.symbol_options, out))
        return false;
    out->Encode(w.min);
    out->Encode(w.max);
    out->Encode(g.min, sizeof g.min);
    out->Encode(g.range);
    out->Encode(static_cast<uint8_t>(t.opts.position_bits));
    return true;
}

// write() gives exactly draco, Draco's bitstream of pos.
bool same_as(const sf_mesh_template &t, const std::vector<float> &pos,
             const draco::EncoderBuffer &draco, std::vector<int32_t> *q,
             std::vector<uint32_t> *sym, draco::EncoderBuffer *ours)
{
    return write(t, pos.data(), q, sym, ours) && ours->size() == draco.size() &&
           std::memcmp(ours->data(), draco.data(), ours->size()) == 0;
}

// ---- learning ----

struct Learner {
    const sf_character *c;
    draco::Mesh &mesh;
    draco::PointAttribute *positions;
    draco::Encoder &encoder;
    draco::EncoderBuffer buffer;

    // Draco's bitstream of pos (n_vertices × 3) into buffer.
    bool draco_encode(const std::vector<float> &pos)
    {
        std::memcpy(positions->GetAddress(draco::AttributeValueIndex(0)), pos.data(),
                    sizeof(float) * pos.size());
        buffer.Clear();
        return encoder.EncodeMeshToBuffer(mesh, &buffer).ok();
    }
};

// Entry p -> our vertex: the order of Draco's attribute traversal, which is
// not the decoded points' order (the decoder numbers points by its
// connectivity decoding). The vertex indices, encoded as positions at 20
// bits by an encoder of the same connectivity method and speed (the
// traversal depends on nothing else) with prediction NONE and the values
// stored as they are, sit as 3-byte values just before the quantisation's
// 17 bytes, in entry order; Draco's grid of them (grid_of) turns them back
// into indices. Each vertex of a face must come once.
bool learn_order(Learner &l, const sf_draco_opts &o, sf_mesh_template *t)
{
    const int nv = l.c->n_vertices;
    std::vector<float> ids(3 * static_cast<size_t>(nv));
    for (int v = 0; v < nv; v++) {
        ids[3 * v] = static_cast<float>(v & 1023);
        ids[3 * v + 1] = static_cast<float>((v >> 10) & 1023);
        ids[3 * v + 2] = static_cast<float>(v >> 20);
    }
    draco::Encoder plain;
    plain.SetSpeedOptions(o.speed, o.speed);
    plain.SetEncodingMethod(o.sequential ? draco::MESH_SEQUENTIAL_ENCODING : draco::MESH_EDGEBREAKER_ENCODING);
    plain.SetAttributeQuantization(draco::GeometryAttribute::POSITION, 20);
    plain.SetAttributePredictionScheme(draco::GeometryAttribute::POSITION, draco::PREDICTION_NONE);
    plain.options().SetGlobalBool("use_built_in_attribute_compression", false);
    std::memcpy(l.positions->GetAddress(draco::AttributeValueIndex(0)), ids.data(),
                sizeof(float) * ids.size());
    draco::EncoderBuffer buf;
    if (!plain.EncodeMeshToBuffer(l.mesh, &buf).ok())
        return false;
    draco::DecoderBuffer in;
    in.Init(buf.data(), buf.size());
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&in);
    if (!decoded.ok())
        return false;
    const size_t n = decoded.value()->num_points(), quant = 3 * 4 + 4 + 1;
    const unsigned char *d = reinterpret_cast<const unsigned char *>(buf.data());
    if (n == 0 || buf.size() < quant + 9 * n + 2)
        return false;
    const unsigned char *values = d + buf.size() - quant - 9 * n;
    if (values[-1] != 3 || values[-2] != 0) // 3 bytes a value, "not compressed"
        return false;
    Grid g;
    if (!grid_of(ids.data(), nv, &g))
        return false;
    std::vector<char> seen(nv);
    t->order.resize(n);
    for (size_t p = 0; p < n; p++) {
        long id[3];
        for (int c = 0; c < 3; c++) {
            const unsigned char *x = values + 3 * (3 * p + c);
            uint32_t sym = x[0] | (x[1] << 8) | (static_cast<uint32_t>(x[2]) << 16);
            // zig-zag of q >= 0 is 2q; q = round((id - min) * (2^20 - 1) / range)
            id[c] = std::lround((sym >> 1) * static_cast<double>(g.range) / 1048575.0 + g.min[c]);
        }
        long v = id[0] + 1024 * id[1] + 1048576 * id[2];
        if ((id[0] | id[1] | id[2]) < 0 || v >= nv || seen[v])
            return false;
        seen[v] = 1;
        t->order[p] = static_cast<int>(v);
    }
    return true;
}

// Our triangles (the faces fanned as the encoder gets them) in entries.
std::vector<int> entry_triangles(const sf_character *c, const std::vector<int> &order)
{
    std::vector<int> entry(c->n_vertices, -1), tri;
    for (size_t p = 0; p < order.size(); p++)
        entry[order[p]] = static_cast<int>(p);
    for (int f = 0; f < c->n_faces; f++) {
        const int *v = c->face_vertices + c->face_start[f];
        for (int k = 1; k + 1 < c->face_start[f + 1] - c->face_start[f]; k++)
            if (entry[v[0]] >= 0 && entry[v[k]] >= 0 && entry[v[k + 1]] >= 0)
                tri.insert(tri.end(), {entry[v[0]], entry[v[k]], entry[v[k + 1]]});
    }
    return tri;
}

// Every predictor Draco could have used for each entry: for a triangle
// (p, a, b) and each other triangle across edge (a, b) with third vertex o,
// a + b - o if all three come before p; and p - 1.
std::vector<std::vector<Predictor>> candidates(size_t n, const std::vector<int> &tri)
{
    // (edge, face) for every triangle edge, sorted: the faces across an edge
    // are then one equal range (a std::map of them cost ~60 ms here).
    const size_t nt = tri.size() / 3;
    std::vector<std::pair<uint64_t, int>> edges;
    edges.reserve(3 * nt);
    auto key = [](int a, int b) {
        return static_cast<uint64_t>(std::min(a, b)) << 32 | static_cast<uint32_t>(std::max(a, b));
    };
    for (size_t f = 0; f < nt; f++)
        for (int k = 0; k < 3; k++)
            edges.emplace_back(key(tri[3 * f + (k + 1) % 3], tri[3 * f + (k + 2) % 3]),
                               static_cast<int>(f));
    std::sort(edges.begin(), edges.end());
    std::vector<std::vector<Predictor>> out(n);
    for (size_t p = 1; p < n; p++)
        out[p].push_back({static_cast<int32_t>(p - 1), static_cast<int32_t>(p - 1),
                          static_cast<int32_t>(p - 1)});
    for (size_t f = 0; f < nt; f++)
        for (int k = 0; k < 3; k++) {
            int p = tri[3 * f + k], a = tri[3 * f + (k + 1) % 3], b = tri[3 * f + (k + 2) % 3];
            if (a > b)
                std::swap(a, b);
            auto at = std::lower_bound(edges.begin(), edges.end(), std::make_pair(key(a, b), 0));
            for (; at != edges.end() && at->first == key(a, b); ++at) {
                const size_t g = static_cast<size_t>(at->second);
                if (g == f)
                    continue;
                int o = tri[3 * g] + tri[3 * g + 1] + tri[3 * g + 2] - a - b;
                if (a >= p || b >= p || o >= p)
                    continue;
                Predictor x{a, b, o};
                if (std::find(out[p].begin(), out[p].end(), x) == out[p].end())
                    out[p].push_back(x);
            }
        }
    return out;
}

// A probe pose: every coordinate in the middle of the box at random, one
// vertex per axis at each end (so the grid is the box and the wrap's clamp
// rarely hides a candidate), different each seed.
std::vector<float> probe(int nv, uint64_t seed)
{
    uint64_t s = seed * 0x9E3779B97F4A7C15ull + 1;
    auto next = [&s]() { // splitmix64
        uint64_t z = (s += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    };
    std::vector<float> pos(3 * static_cast<size_t>(nv));
    for (float &x : pos)
        x = static_cast<float>(-5.0 + 10.0 * (0.35 + 0.3 * static_cast<double>(next() >> 11) / 9007199254740992.0));
    for (int c = 0; c < 3; c++) {
        pos[3 * (next() % nv) + c] = -5.0f;
        pos[3 * (next() % nv) + c] = 5.0f;
    }
    return pos;
}

// Where the corrections start in Draco's bitstream d of a probe: the first
// byte after the constant prefix, at most common (the length d shares with
// another probe's bitstream), after a 1 ("compressed"), from where
// DecodeSymbols reads exactly up to the 25 per-pose bytes.
bool find_corrections(const unsigned char *d, size_t size, size_t common, size_t n_values,
                      size_t *at, std::vector<uint32_t> *sym)
{
    if (size < kSuffixBytes + 8)
        return false;
    const size_t end = size - kSuffixBytes;
    // The symbol coder's layout depends on the bitstream version: the
    // header's (after "DRACO", major and minor bytes).
    const uint16_t version = DRACO_BITSTREAM_VERSION(d[5], d[6]);
    sym->resize(n_values);
    for (size_t a = std::min(common, end); a >= 1; a--) {
        if (d[a - 1] != 1)
            continue;
        draco::DecoderBuffer in;
        in.Init(reinterpret_cast<const char *>(d + a), end - a);
        in.set_bitstream_version(version);
        if (draco::DecodeSymbols(static_cast<uint32_t>(n_values), 3, &in, sym->data()) &&
            in.remaining_size() == 0) {
            *at = a;
            return true;
        }
    }
    return false;
}

size_t common_length(const draco::EncoderBuffer &x, const draco::EncoderBuffer &y)
{
    size_t n = std::min(x.size(), y.size()), i = 0;
    while (i < n && x.data()[i] == y.data()[i])
        i++;
    return i;
}

std::shared_ptr<sf_mesh_template> learn(const sf_character *c, const sf_draco_opts &o,
                                        Learner &l)
{
    auto t = std::make_shared<sf_mesh_template>();
    t->opts = o;
    t->n_vertices = c->n_vertices;
    draco::SetSymbolEncodingCompressionLevel(&t->symbol_options, 10 - o.speed);
    if (!learn_order(l, o, t.get()))
        return nullptr;
    const size_t n = t->order.size();
    std::vector<std::vector<Predictor>> cand = candidates(n, entry_triangles(c, t->order));

    // Three probes; each entry keeps the candidates that reproduce Draco's
    // corrections of all of them.
    const int n_probes = 3;
    std::vector<std::vector<float>> probes;
    std::vector<draco::EncoderBuffer> streams(n_probes);
    for (int k = 0; k < n_probes; k++) {
        probes.push_back(probe(c->n_vertices, static_cast<uint64_t>(k) + 1));
        if (!l.draco_encode(probes[k]))
            return nullptr;
        streams[k].Encode(l.buffer.data(), l.buffer.size());
    }
    size_t common = common_length(streams[0], streams[1]), at = 0;
    std::vector<int32_t> q(3 * n);
    std::vector<uint32_t> draco_sym;
    for (int k = 0; k < n_probes; k++) {
        const unsigned char *d = reinterpret_cast<const unsigned char *>(streams[k].data());
        size_t here = 0;
        if (!find_corrections(d, streams[k].size(), k == 0 ? common : at, 3 * n, &here, &draco_sym) ||
            (k > 0 && here != at))
            return nullptr;
        at = here;
        Grid g;
        if (!grid_of(probes[k].data(), c->n_vertices, &g))
            return nullptr;
        quantise(*t, probes[k].data(), g, q.data());
        const Wrap w = wrap_of(q.data(), q.size());
        for (int i = 0; i < 3; i++)
            if (symbol(w, q[i], 0) != draco_sym[i])
                return nullptr;
        for (size_t p = 1; p < n; p++) {
            auto &cp = cand[p];
            cp.erase(std::remove_if(cp.begin(), cp.end(),
                                    [&](const Predictor &x) {
                                        for (int i = 0; i < 3; i++) {
                                            int64_t pred = static_cast<int64_t>(q[3 * x.a + i]) +
                                                           q[3 * x.b + i] - q[3 * x.o + i];
                                            if (symbol(w, q[3 * p + i], pred) != draco_sym[3 * p + i])
                                                return true;
                                        }
                                        return false;
                                    }),
                     cp.end());
        }
    }
    t->predict.assign(n, Predictor{0, 0, 0});
    for (size_t p = 1; p < n; p++) {
        if (cand[p].size() != 1) // unmatched, or ambiguous
            return nullptr;
        t->predict[p] = cand[p][0];
    }
    t->prefix.assign(streams[0].data(), streams[0].data() + at);
    // Held to Draco's bytes of the first probe here, where they are at hand
    // (holds() takes the other poses).
    std::vector<uint32_t> sym;
    draco::EncoderBuffer ours;
    if (!same_as(*t, probes[0], streams[0], &q, &sym, &ours))
        return nullptr;
    return t;
}

// Held to Draco byte for byte (besides the first probe, which learn
// checked on the bytes it had): one pose spread over the whole box, one far
// from the origin at a tiny scale, and the character's neutral (when it
// has its poses).
bool holds(const sf_character *c, const sf_mesh_template &t, Learner &l)
{
    std::vector<std::vector<float>> poses;
    std::vector<float> spread = probe(c->n_vertices, 99);
    for (size_t i = 0; i < spread.size(); i++)
        spread[i] = static_cast<float>((i * 104729) % 100003) / 100002.0f * 20.0f - 10.0f;
    poses.push_back(spread);
    std::vector<float> far = probe(c->n_vertices, 7);
    for (float &x : far)
        x = 1000.0f + 0.001f * x;
    poses.push_back(far);
    if (c->poses) {
        std::vector<float> neutral(c->poses, c->poses + 3 * static_cast<size_t>(c->n_vertices));
        poses.push_back(neutral);
    }
    std::vector<int32_t> q;
    std::vector<uint32_t> sym;
    draco::EncoderBuffer ours;
    for (const auto &pos : poses)
        if (!l.draco_encode(pos) || !same_as(t, pos, l.buffer, &q, &sym, &ours))
            return false;
    return true;
}

} // namespace

std::shared_ptr<const sf_mesh_template> sf_mesh_template_learn(const sf_character *c,
                                                               const sf_draco_opts &o,
                                                               draco::Mesh &mesh,
                                                               draco::PointAttribute *positions,
                                                               draco::Encoder &encoder)
{
    if (c->n_vertices <= 0 || c->n_faces <= 0)
        return nullptr;
    Learner l{c, mesh, positions, encoder, {}};
    std::shared_ptr<const sf_mesh_template> t = learn(c, o, l);
    if (t && !holds(c, *t, l))
        t = nullptr;
    return t;
}

bool sf_mesh_template_write(sf_mesh_writer &w, const float *positions, draco::EncoderBuffer *out)
{
    return w.t && write(*w.t, positions, &w.quantised, &w.symbols, out);
}

bool sf_draco_positions_encodable(const float *positions, int n_vertices)
{
    Grid g;
    return n_vertices <= 0 || grid_of(positions, n_vertices, &g);
}
