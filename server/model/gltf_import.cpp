// The glTF importer behind gltf_import.h: tinygltf parses the file,
// meshoptimizer decodes EXT_meshopt_compression views, and every read of an
// accessor is bounds-checked here (tinygltf does not check accessors against
// their buffers).
#include "gltf_import.h"

#include <jansson.h>
#include <meshoptimizer.h>
#include <tiny_gltf.h>
#include <draco/compression/decode.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <cstring>
#include <set>
#include <string>
#include <vector>

extern "C" {
#include "view.h"
}

namespace {

struct failure {
    sf_code code;
    std::string message;
};

[[noreturn]] void fail(const std::string &m, sf_code code = SF_ERR_FORMAT)
{
    throw failure{code, m};
}

const tinygltf::Value *member(const tinygltf::Value &v, const char *key)
{
    return v.IsObject() && v.Has(key) ? &v.Get(key) : nullptr;
}

size_t number(const tinygltf::Value &v, const char *key, size_t fallback,
              const char *ext = "EXT_meshopt_compression")
{
    const tinygltf::Value *m = member(v, key);
    if (!m)
        return fallback;
    if (!m->IsNumber() && !m->IsInt())
        fail(std::string(ext) + ": '" + key + "' is not a number");
    double d = m->GetNumberAsDouble();
    if (!(d >= 0 && d < 1e12))
        fail(std::string(ext) + ": '" + key + "' is out of range");
    return static_cast<size_t>(d);
}

// Every EXT_meshopt_compression view decoded into a buffer of its own.
void decode_meshopt(tinygltf::Model &m)
{
    for (tinygltf::BufferView &bv : m.bufferViews) {
        auto it = bv.extensions.find("EXT_meshopt_compression");
        if (it == bv.extensions.end())
            continue;
        const tinygltf::Value &e = it->second;
        size_t buffer = number(e, "buffer", SIZE_MAX), offset = number(e, "byteOffset", 0);
        size_t length = number(e, "byteLength", SIZE_MAX), stride = number(e, "byteStride", 0);
        size_t count = number(e, "count", SIZE_MAX);
        const tinygltf::Value *mode = member(e, "mode"), *filter = member(e, "filter");
        if (buffer >= m.buffers.size() || length > m.buffers[buffer].data.size() ||
            offset > m.buffers[buffer].data.size() - length)
            fail("EXT_meshopt_compression: a view's bytes lie outside its buffer");
        if (stride == 0 || stride > 256 || count > (size_t(1) << 28) / stride)
            fail("EXT_meshopt_compression: a view's count or byteStride is out of range");
        std::vector<unsigned char> out(count * stride);
        const unsigned char *src = m.buffers[buffer].data.data() + offset;
        std::string how = mode && mode->IsString() ? mode->Get<std::string>() : "";
        int rc;
        if (how == "ATTRIBUTES") {
            if (stride % 4)
                fail("EXT_meshopt_compression: ATTRIBUTES with a byteStride not a multiple of 4");
            rc = meshopt_decodeVertexBuffer(out.data(), count, stride, src, length);
        } else if (how == "TRIANGLES" || how == "INDICES") {
            if (stride != 2 && stride != 4)
                fail("EXT_meshopt_compression: indices of byteStride other than 2 or 4");
            rc = how == "TRIANGLES"
                     ? (count % 3 ? -1 : meshopt_decodeIndexBuffer(out.data(), count, stride, src, length))
                     : meshopt_decodeIndexSequence(out.data(), count, stride, src, length);
        } else {
            fail("EXT_meshopt_compression: unknown mode");
        }
        if (rc != 0)
            fail("EXT_meshopt_compression: a view does not decode");
        std::string f = filter && filter->IsString() ? filter->Get<std::string>() : "NONE";
        if (f == "OCTAHEDRAL" && (stride == 4 || stride == 8))
            meshopt_decodeFilterOct(out.data(), count, stride);
        else if (f == "QUATERNION" && stride == 8)
            meshopt_decodeFilterQuat(out.data(), count, stride);
        else if (f == "EXPONENTIAL" && stride % 4 == 0)
            meshopt_decodeFilterExp(out.data(), count, stride);
        else if (f != "NONE")
            fail("EXT_meshopt_compression: filter " + f + " with byteStride " +
                 std::to_string(stride));
        tinygltf::Buffer decoded;
        decoded.data = std::move(out);
        m.buffers.push_back(std::move(decoded));
        bv.buffer = static_cast<int>(m.buffers.size() - 1);
        bv.byteOffset = 0;
        bv.byteLength = count * stride;
        bv.byteStride = how == "ATTRIBUTES" && bv.byteStride ? bv.byteStride : 0;
    }
}

// A new buffer of bytes, and a view over all of it: its index.
int add_view(tinygltf::Model &m, std::vector<unsigned char> bytes)
{
    tinygltf::Buffer b;
    b.data = std::move(bytes);
    m.buffers.push_back(std::move(b));
    tinygltf::BufferView bv;
    bv.buffer = static_cast<int>(m.buffers.size() - 1);
    bv.byteOffset = 0;
    bv.byteLength = m.buffers.back().data.size();
    m.bufferViews.push_back(bv);
    return static_cast<int>(m.bufferViews.size() - 1);
}

// Every KHR_draco_mesh_compression primitive decoded by Draco's decoder: its
// POSITION and indices accessors then read plain float and uint32 views of
// their own, in the decoded point order. The extension makes that order the
// order of the primitive's uncompressed accessors, its morph targets among
// them (exporters encode such meshes sequentially, which keeps it).
void decode_draco(tinygltf::Model &m)
{
    static const char ext[] = "KHR_draco_mesh_compression";
    for (tinygltf::Mesh &me : m.meshes)
        for (tinygltf::Primitive &p : me.primitives) {
            auto it = p.extensions.find(ext);
            if (it == p.extensions.end())
                continue;
            const tinygltf::Value &e = it->second;
            size_t view = number(e, "bufferView", SIZE_MAX, ext);
            const tinygltf::Value *attrs = member(e, "attributes");
            size_t id = attrs ? number(*attrs, "POSITION", SIZE_MAX, ext) : SIZE_MAX;
            auto pos = p.attributes.find("POSITION");
            if (id > INT32_MAX || pos == p.attributes.end() || p.indices < 0)
                fail("KHR_draco_mesh_compression: a primitive without POSITION or indices");
            if (view >= m.bufferViews.size())
                fail("KHR_draco_mesh_compression: its bufferView does not exist");
            const tinygltf::BufferView &bv = m.bufferViews[view];
            if (bv.buffer < 0 || size_t(bv.buffer) >= m.buffers.size() ||
                bv.byteLength > m.buffers[bv.buffer].data.size() ||
                bv.byteOffset > m.buffers[bv.buffer].data.size() - bv.byteLength)
                fail("KHR_draco_mesh_compression: its bytes lie outside their buffer");
            draco::DecoderBuffer in;
            in.Init(reinterpret_cast<const char *>(m.buffers[bv.buffer].data.data() + bv.byteOffset),
                    bv.byteLength);
            draco::Decoder decoder;
            auto decoded = decoder.DecodeMeshFromBuffer(&in);
            if (!decoded.ok())
                fail(std::string("KHR_draco_mesh_compression: a primitive does not decode (") +
                     decoded.status().error_msg() + ")");
            std::unique_ptr<draco::Mesh> dm = std::move(decoded).value();
            const draco::PointAttribute *a = dm->GetAttributeByUniqueId(uint32_t(id));
            if (!a || a->num_components() != 3)
                fail("KHR_draco_mesh_compression: no 3-component attribute of the POSITION id");
            size_t n = dm->num_points(), nf = dm->num_faces();
            if (n > (size_t(1) << 24) || nf > (size_t(1) << 25))
                fail("KHR_draco_mesh_compression: too many points or faces");
            tinygltf::Accessor &pa = m.accessors.at(size_t(pos->second));
            tinygltf::Accessor &ia = m.accessors.at(size_t(p.indices));
            if (pa.count != n || ia.count != 3 * nf)
                fail("KHR_draco_mesh_compression: the decoded counts are not the accessors'");
            std::vector<unsigned char> xyz(12 * n), tri(12 * nf);
            for (size_t i = 0; i < n; i++) {
                float v[3];
                if (!a->ConvertValue<float>(a->mapped_index(draco::PointIndex(uint32_t(i))), 3, v))
                    fail("KHR_draco_mesh_compression: a position does not convert to float");
                std::memcpy(&xyz[12 * i], v, 12);
            }
            for (size_t f = 0; f < nf; f++) {
                const draco::Mesh::Face &face = dm->face(draco::FaceIndex(uint32_t(f)));
                for (int k = 0; k < 3; k++) {
                    uint32_t v = face[k].value();
                    std::memcpy(&tri[12 * f + 4 * k], &v, 4);
                }
            }
            pa.bufferView = add_view(m, std::move(xyz));
            pa.byteOffset = 0;
            pa.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
            pa.normalized = false;
            pa.sparse.isSparse = false;
            ia.bufferView = add_view(m, std::move(tri));
            ia.byteOffset = 0;
            ia.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
            ia.sparse.isSparse = false;
            // Texture coordinates, where compressed with the positions.
            size_t uv_id = attrs ? number(*attrs, "TEXCOORD_0", SIZE_MAX, ext) : SIZE_MAX;
            auto uv = p.attributes.find("TEXCOORD_0");
            const draco::PointAttribute *ua =
                uv_id <= INT32_MAX ? dm->GetAttributeByUniqueId(uint32_t(uv_id)) : nullptr;
            if (uv != p.attributes.end() && ua && ua->num_components() == 2) {
                tinygltf::Accessor &ta = m.accessors.at(size_t(uv->second));
                if (ta.count != n)
                    fail("KHR_draco_mesh_compression: the decoded TEXCOORD_0 count is not its accessor's");
                std::vector<unsigned char> st(8 * n);
                for (size_t i = 0; i < n; i++) {
                    float v[2];
                    if (!ua->ConvertValue<float>(ua->mapped_index(draco::PointIndex(uint32_t(i))), 2, v))
                        fail("KHR_draco_mesh_compression: a texture coordinate does not convert to float");
                    std::memcpy(&st[8 * i], v, 8);
                }
                ta.bufferView = add_view(m, std::move(st));
                ta.byteOffset = 0;
                ta.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
                ta.normalized = false;
                ta.sparse.isSparse = false;
            } else if (uv != p.attributes.end()) {
                p.attributes.erase(uv); // not in the Draco data: read as none
            }
            p.extensions.erase(it);
        }
}

size_t component_size(int type)
{
    switch (type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: fail("an accessor has an unknown component type");
    }
}

double component(const unsigned char *p, int type, bool normalized)
{
    switch (type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
        int8_t v; std::memcpy(&v, p, 1);
        return normalized ? std::fmax(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? *p / 255.0 : *p;
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
        int16_t v; std::memcpy(&v, p, 2);
        return normalized ? std::fmax(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t v; std::memcpy(&v, p, 2);
        return normalized ? v / 65535.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_INT: { int32_t v; std::memcpy(&v, p, 4); return v; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { uint32_t v; std::memcpy(&v, p, 4); return v; }
    default: { float v; std::memcpy(&v, p, 4); return v; }
    }
}

// count elements of n components at view + offset (stride 0: packed), checked.
void read_view(const tinygltf::Model &m, int view, size_t offset, size_t count, int n, int type,
               bool normalized, double *out)
{
    if (view < 0 || static_cast<size_t>(view) >= m.bufferViews.size())
        fail("an accessor names no buffer view");
    const tinygltf::BufferView &bv = m.bufferViews[view];
    if (bv.buffer < 0 || static_cast<size_t>(bv.buffer) >= m.buffers.size())
        fail("a buffer view names no buffer");
    const std::vector<unsigned char> &buf = m.buffers[bv.buffer].data;
    size_t elem = component_size(type) * n, stride = bv.byteStride ? bv.byteStride : elem;
    if (bv.byteLength > buf.size() || bv.byteOffset > buf.size() - bv.byteLength)
        fail("a buffer view lies outside its buffer (a Draco or meshopt file read without its decoder?)");
    if (count == 0)
        return;
    // offset + (count − 1)·stride + elem ≤ byteLength, without overflow.
    if (stride < elem || elem > bv.byteLength || offset > bv.byteLength - elem ||
        count - 1 > (bv.byteLength - elem - offset) / stride)
        fail("an accessor reads past the end of its buffer view");
    const unsigned char *p = buf.data() + bv.byteOffset + offset;
    for (size_t i = 0; i < count; i++)
        for (int j = 0; j < n; j++)
            out[i * n + j] = component(p + i * stride + j * component_size(type), type, normalized);
}

// An accessor's values as doubles, n components each (VEC3: 3, VEC2: 2, SCALAR: 1).
std::vector<double> read_accessor(const tinygltf::Model &m, int index, int n)
{
    if (index < 0 || static_cast<size_t>(index) >= m.accessors.size())
        fail("an attribute names no accessor");
    const tinygltf::Accessor &a = m.accessors[index];
    int want = n == 3 ? TINYGLTF_TYPE_VEC3 : n == 2 ? TINYGLTF_TYPE_VEC2 : TINYGLTF_TYPE_SCALAR;
    if (a.type != want)
        fail(n == 3 ? "a POSITION accessor is not VEC3"
             : n == 2 ? "a TEXCOORD_0 accessor is not VEC2"
                      : "an index accessor is not SCALAR");
    if (a.count > (size_t(1) << 26))
        fail("an accessor holds more than 2^26 elements");
    std::vector<double> out(a.count * n, 0.0);
    if (a.bufferView >= 0)
        read_view(m, a.bufferView, a.byteOffset, a.count, n, a.componentType, a.normalized,
                  out.data());
    if (a.sparse.isSparse) {
        size_t k = static_cast<size_t>(a.sparse.count);
        if (a.sparse.count < 0 || k > a.count)
            fail("a sparse accessor has more values than elements");
        std::vector<double> idx(k), val(k * n);
        read_view(m, a.sparse.indices.bufferView, a.sparse.indices.byteOffset, k, 1,
                  a.sparse.indices.componentType, false, idx.data());
        read_view(m, a.sparse.values.bufferView, a.sparse.values.byteOffset, k, n,
                  a.componentType, a.normalized, val.data());
        for (size_t i = 0; i < k; i++) {
            if (!(idx[i] >= 0 && idx[i] < static_cast<double>(a.count)))
                fail("a sparse accessor's index is out of range");
            std::memcpy(&out[static_cast<size_t>(idx[i]) * n], &val[i * n], sizeof(double) * n);
        }
    }
    return out;
}

// The node's world transform (column-major 4×4) times its parent's.
void local_matrix(const tinygltf::Node &nd, double *mat)
{
    double t[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    if (nd.matrix.size() == 16) {
        for (int i = 0; i < 16; i++)
            t[i] = nd.matrix[i];
    } else {
        double q[4] = {0, 0, 0, 1}, s[3] = {1, 1, 1}, tr[3] = {0, 0, 0};
        for (size_t i = 0; i < 4 && nd.rotation.size() == 4; i++)
            q[i] = nd.rotation[i];
        for (size_t i = 0; i < 3 && nd.scale.size() == 3; i++)
            s[i] = nd.scale[i];
        for (size_t i = 0; i < 3 && nd.translation.size() == 3; i++)
            tr[i] = nd.translation[i];
        double x = q[0], y = q[1], z = q[2], w = q[3];
        double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
                       2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                       2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)};
        for (int c = 0; c < 3; c++)
            for (int row = 0; row < 3; row++)
                t[c * 4 + row] = r[c * 3 + row] * s[c];
        for (int row = 0; row < 3; row++)
            t[12 + row] = tr[row];
    }
    std::memcpy(mat, t, sizeof t);
}

void multiply(const double *a, const double *b, double *out) // out = a · b
{
    double r[16];
    for (int c = 0; c < 4; c++)
        for (int row = 0; row < 4; row++) {
            double s = 0;
            for (int k = 0; k < 4; k++)
                s += a[k * 4 + row] * b[c * 4 + k];
            r[c * 4 + row] = s;
        }
    std::memcpy(out, r, sizeof r);
}

// The first node with a mesh that has morph targets, depth first in scene order.
bool find_mesh(const tinygltf::Model &m, int node, const double *parent, int depth, int *mesh,
               double *world)
{
    if (node < 0 || static_cast<size_t>(node) >= m.nodes.size() || depth > 64)
        fail("the node hierarchy is broken (a child out of range or a cycle)");
    const tinygltf::Node &nd = m.nodes[node];
    double local[16], here[16];
    local_matrix(nd, local);
    multiply(parent, local, here);
    if (nd.mesh >= 0 && static_cast<size_t>(nd.mesh) < m.meshes.size())
        for (const tinygltf::Primitive &p : m.meshes[nd.mesh].primitives)
            if (!p.targets.empty()) {
                *mesh = nd.mesh;
                std::memcpy(world, here, sizeof here);
                return true;
            }
    for (int child : nd.children)
        if (find_mesh(m, child, here, depth + 1, mesh, world))
            return true;
    return false;
}

struct geometry {
    std::vector<double> neutral;             // n × 3, cm
    std::vector<std::vector<double>> deltas; // per target, n × 3, cm
    std::vector<std::vector<int>> faces;
    std::vector<std::string> names;
    std::vector<double> uvs; // TEXCOORD_0 of every primitive, else empty
    bool uvs_everywhere = true;
    std::vector<double> ranges; // per target: min, max (mesh.extras.targetRanges), else empty
};

// One [min, max] of mesh.extras.targetRanges into ranges[2t], [2t + 1].
void read_range(const tinygltf::Value &v, const std::string &what, size_t t,
                std::vector<double> &ranges)
{
    if (!v.IsArray() || v.ArrayLen() != 2 || !(v.Get(0).IsNumber() || v.Get(0).IsInt()) ||
        !(v.Get(1).IsNumber() || v.Get(1).IsInt()))
        fail("mesh.extras.targetRanges: " + what + " is not a [min, max] pair of numbers");
    double lo = v.Get(0).GetNumberAsDouble(), hi = v.Get(1).GetNumberAsDouble();
    if (!(lo < hi) || !std::isfinite(lo) || !std::isfinite(hi) || std::fabs(lo) > 1000 ||
        std::fabs(hi) > 1000)
        fail("mesh.extras.targetRanges: " + what + ": min must be below max, both within ±1000");
    ranges[2 * t] = lo;
    ranges[2 * t + 1] = hi;
}

// The rig's own ranges for its weights: mesh.extras.targetRanges, a
// [min, max] per morph target in target order or {"name": [min, max], ...}
// for some (this project's convention: Blender keeps a shape key's slider
// range but its exporter writes none). Targets not named keep [0, 1].
void read_ranges(const tinygltf::Value &extras, geometry &g)
{
    const tinygltf::Value *r = member(extras, "targetRanges");
    if (!r)
        return;
    size_t n = g.names.size();
    g.ranges.assign(2 * n, 0.0);
    for (size_t t = 0; t < n; t++)
        g.ranges[2 * t + 1] = 1.0;
    if (r->IsArray()) {
        if (r->ArrayLen() != n)
            fail("mesh.extras.targetRanges has " + std::to_string(r->ArrayLen()) +
                 " entries for " + std::to_string(n) + " morph targets");
        for (size_t t = 0; t < n; t++)
            read_range(r->Get(int(t)), "entry " + std::to_string(t), t, g.ranges);
    } else if (r->IsObject()) {
        for (const std::string &key : r->Keys()) {
            size_t t = std::find(g.names.begin(), g.names.end(), key) - g.names.begin();
            if (t == n)
                fail("mesh.extras.targetRanges names '" + key + "', which is no morph target");
            read_range(r->Get(key), "'" + key + "'", t, g.ranges);
        }
    } else {
        fail("mesh.extras.targetRanges is neither a list nor an object");
    }
}

void read_mesh(const tinygltf::Model &m, int mesh, const double *world, geometry &g)
{
    const tinygltf::Mesh &me = m.meshes[mesh];
    size_t n_targets = 0;
    for (const tinygltf::Primitive &p : me.primitives)
        n_targets = std::max(n_targets, p.targets.size());
    g.deltas.assign(n_targets, {});
    for (const tinygltf::Primitive &p : me.primitives) {
        if (p.mode != TINYGLTF_MODE_TRIANGLES && p.mode != -1)
            continue; // points and lines carry no face
        if (p.targets.size() != n_targets)
            fail("the mesh's primitives have different numbers of morph targets");
        auto pos = p.attributes.find("POSITION");
        if (pos == p.attributes.end())
            fail("a primitive has no POSITION");
        std::vector<double> v = read_accessor(m, pos->second, 3);
        size_t base = g.neutral.size() / 3, n = v.size() / 3;
        for (size_t i = 0; i < n; i++)
            for (int r = 0; r < 3; r++) {
                double x = world[12 + r];
                for (int k = 0; k < 3; k++)
                    x += world[k * 4 + r] * v[3 * i + k];
                g.neutral.push_back(100.0 * x); // metres to cm
            }
        for (size_t t = 0; t < n_targets; t++) {
            auto tp = p.targets[t].find("POSITION");
            std::vector<double> d = tp == p.targets[t].end() ? std::vector<double>(3 * n, 0.0)
                                                             : read_accessor(m, tp->second, 3);
            if (d.size() != 3 * n)
                fail("a morph target has another vertex count than its primitive");
            for (size_t i = 0; i < n; i++)
                for (int r = 0; r < 3; r++) {
                    double x = 0;
                    for (int k = 0; k < 3; k++)
                        x += world[k * 4 + r] * d[3 * i + k];
                    g.deltas[t].push_back(100.0 * x);
                }
        }
        auto uv = p.attributes.find("TEXCOORD_0");
        if (uv == p.attributes.end()) {
            g.uvs_everywhere = false;
        } else if (g.uvs_everywhere) {
            std::vector<double> t = read_accessor(m, uv->second, 2);
            if (t.size() != 2 * n)
                fail("a TEXCOORD_0 accessor has another vertex count than its POSITION");
            g.uvs.insert(g.uvs.end(), t.begin(), t.end());
        }
        std::vector<double> idx;
        if (p.indices >= 0)
            idx = read_accessor(m, p.indices, 1);
        else
            for (size_t i = 0; i < n; i++)
                idx.push_back(static_cast<double>(i));
        if (idx.size() % 3)
            fail("a primitive's indices are not whole triangles");
        for (double x : idx)
            if (!(x >= 0 && x < static_cast<double>(n)))
                fail("a primitive's index is out of range");
        // Pairs fanned from a quad, (a, b, c) then (a, c, d), become the quad again.
        for (size_t t = 0; t < idx.size(); t += 3) {
            int a = int(idx[t]) + int(base), b = int(idx[t + 1]) + int(base),
                c = int(idx[t + 2]) + int(base);
            if (a == b || b == c || a == c)
                continue; // a degenerate triangle: no face
            if (t + 5 < idx.size()) {
                int a2 = int(idx[t + 3]) + int(base), c2 = int(idx[t + 4]) + int(base),
                    d = int(idx[t + 5]) + int(base);
                if (a2 == a && c2 == c && d != a && d != b && d != c) {
                    g.faces.push_back({a, b, c, d});
                    t += 3;
                    continue;
                }
            }
            g.faces.push_back({a, b, c});
        }
    }
    if (g.neutral.empty() || g.faces.empty())
        fail("the mesh with morph targets has no triangles");
    // Names: mesh.extras.targetNames, as Blender writes them.
    const tinygltf::Value *names = member(me.extras, "targetNames");
    std::set<std::string> seen;
    for (size_t t = 0; t < n_targets; t++) {
        std::string s = names && names->IsArray() && t < names->ArrayLen() && names->Get(int(t)).IsString()
                            ? names->Get(int(t)).Get<std::string>()
                            : "pose_" + std::to_string(t + 1);
        for (char &ch : s)
            if (static_cast<unsigned char>(ch) < 0x20 || ch == '"' || ch == '\\' || ch == '/')
                ch = '_';
        if (s.empty() || s.size() >= SF_NAME_LEN)
            fail("morph target " + std::to_string(t) + "'s name is empty or over " +
                 std::to_string(SF_NAME_LEN - 1) + " bytes");
        if (s == "neutral" || !seen.insert(s).second)
            fail("two morph targets are called '" + s + "' (or one 'neutral', the base's name)");
        g.names.push_back(s);
    }
    read_ranges(me.extras, g);
}

uint32_t le32(const unsigned char *p) { return p[0] | p[1] << 8 | p[2] << 16 | uint32_t(p[3]) << 24; }

void put_le32(std::vector<unsigned char> &out, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        out.push_back(static_cast<unsigned char>(v >> (8 * i)));
}

// The GLB container checked before tinygltf sees it (it trusts the BIN
// chunk's length: one running past the file was read past the buffer, found
// by fuzz_glb): the header, its length the file's, the JSON chunk and the BIN
// chunk (if any) within it.
void check_container(const unsigned char *data, size_t size)
{
    if (size < 20 || le32(data) != 0x46546C67u)
        fail("not a readable glTF binary: no 'glTF' header (export .glb, not .gltf)");
    if (le32(data + 4) != 2)
        fail("not a readable glTF binary: version " + std::to_string(le32(data + 4)) +
             " (only 2 is read)");
    if (le32(data + 8) != size)
        fail("not a readable glTF binary: truncated or padded (the header says " +
             std::to_string(le32(data + 8)) + " bytes, the file has " + std::to_string(size) + ")");
    size_t json_len = le32(data + 12);
    if (le32(data + 16) != 0x4E4F534Au || json_len > size - 20)
        fail("not a readable glTF binary: its first chunk is not JSON within the file");
    size_t at = 20 + json_len;
    if (size - at >= 8 && le32(data + at + 4) == 0x004E4942u && le32(data + at) > size - at - 8)
        fail("not a readable glTF binary: truncated (the BIN chunk says " +
             std::to_string(le32(data + at)) + " bytes, " + std::to_string(size - at - 8) +
             " follow)");
}

// Two things tinygltf 2.7 refuses that the extensions allow, fixed in the
// GLB's JSON before it reads it (empty: nothing to rewrite):
//  - EXT_meshopt_compression's fallback buffers have no data, and tinygltf
//    would take any buffer without a uri for the BIN chunk and refuse a
//    fallback longer than it: each becomes 1 byte long (its views are
//    decoded into buffers of their own, decode_meshopt);
//  - a KHR_draco_mesh_compression primitive's indices accessor has no view,
//    which tinygltf (built without Draco) calls invalid: it gets the Draco
//    view for now, and its own once decoded (decode_draco).
// The container is check_container's, already checked.
std::vector<unsigned char> for_tinygltf(const unsigned char *data, size_t size)
{
    std::vector<unsigned char> out;
    size_t json_len = le32(data + 12);
    const char *text = reinterpret_cast<const char *>(data + 20);
    static const char fallback[] = "\"fallback\"", draco[] = "KHR_draco_mesh_compression";
    if (std::search(text, text + json_len, fallback, fallback + sizeof fallback - 1) == text + json_len &&
        std::search(text, text + json_len, draco, draco + sizeof draco - 1) == text + json_len)
        return out;
    json_t *root = json_loadb(text, json_len, 0, nullptr);
    json_t *buffers = root ? json_object_get(root, "buffers") : nullptr;
    size_t i, j;
    json_t *b, *mesh, *prim;
    int changed = 0;
    json_array_foreach(buffers, i, b) {
        json_t *f = json_object_get(json_object_get(json_object_get(b, "extensions"),
                                                    "EXT_meshopt_compression"),
                                    "fallback");
        if (json_is_true(f) && !json_object_get(b, "uri")) {
            json_object_set_new(b, "byteLength", json_integer(1));
            changed = 1;
        }
    }
    json_t *accessors = root ? json_object_get(root, "accessors") : nullptr;
    json_array_foreach(root ? json_object_get(root, "meshes") : nullptr, i, mesh) {
        json_array_foreach(json_object_get(mesh, "primitives"), j, prim) {
            json_t *view = json_object_get(json_object_get(json_object_get(prim, "extensions"), draco),
                                           "bufferView");
            json_t *idx = json_object_get(prim, "indices");
            json_t *a = json_is_integer(idx) ? json_array_get(accessors, (size_t)json_integer_value(idx))
                                             : nullptr;
            if (json_is_integer(view) && json_is_object(a) && !json_object_get(a, "bufferView")) {
                json_object_set(a, "bufferView", view);
                changed = 1;
            }
        }
    }
    char *dumped = changed ? json_dumps(root, JSON_COMPACT) : nullptr;
    json_decref(root);
    if (!dumped)
        return out;
    size_t n = std::strlen(dumped), padded = (n + 3) & ~size_t(3), rest = size - 20 - json_len;
    put_le32(out, 0x46546C67u);
    put_le32(out, 2);
    put_le32(out, uint32_t(12 + 8 + padded + rest));
    put_le32(out, uint32_t(padded));
    put_le32(out, 0x4E4F534Au);
    out.insert(out.end(), dumped, dumped + n);
    out.insert(out.end(), padded - n, ' ');
    out.insert(out.end(), data + 20 + json_len, data + size); // the BIN chunk as it was
    std::free(dumped);
    return out;
}

void check_extensions(const tinygltf::Model &m)
{
    static const std::set<std::string> known = {"EXT_meshopt_compression", "KHR_mesh_quantization",
                                                "KHR_draco_mesh_compression",
                                                "KHR_materials_emissive_strength",
                                                "KHR_texture_transform", "KHR_materials_unlit"};
    for (const std::string &e : m.extensionsRequired) {
        if (!known.count(e))
            fail("the file requires the extension " + e + ", which this importer does not know");
    }
}

} // namespace

extern "C" sf_code sf_glb_read_character(const unsigned char *data, size_t size, const char *name,
                                         int min_poses, sf_character *c, sf_error *err)
{
    std::memset(c, 0, sizeof *c);
    try {
        if (size > (size_t(1) << 31))
            fail("the file is over 2 GiB");
        tinygltf::Model m;
        tinygltf::TinyGLTF loader;
        loader.SetImageLoader(
            [](tinygltf::Image *, const int, std::string *, std::string *, int, int,
               const unsigned char *, int, void *) { return true; }, // images are not needed
            nullptr);
        std::string e, w;
        check_container(data, size);
        std::vector<unsigned char> rewritten = for_tinygltf(data, size);
        if (!rewritten.empty())
            data = rewritten.data(), size = rewritten.size();
        if (!loader.LoadBinaryFromMemory(&m, &e, &w, data, static_cast<unsigned>(size), ""))
            fail("not a readable glTF binary: " + (e.empty() ? std::string("?") : e.substr(0, 300)));
        check_extensions(m);
        decode_meshopt(m);
        decode_draco(m);
        const double identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
        double world[16];
        int mesh = -1;
        int scene = m.defaultScene >= 0 && size_t(m.defaultScene) < m.scenes.size() ? m.defaultScene
                    : m.scenes.empty() ? -1 : 0;
        if (scene >= 0) {
            for (int n : m.scenes[scene].nodes)
                if (find_mesh(m, n, identity, 0, &mesh, world))
                    break;
        } else {
            for (size_t n = 0; n < m.nodes.size() && mesh < 0; n++)
                find_mesh(m, int(n), identity, 0, &mesh, world);
        }
        if (mesh < 0)
            fail("no mesh with morph targets: export the example poses as shape keys (morph "
                 "targets) of one mesh");
        geometry g;
        read_mesh(m, mesh, world, g);
        size_t nv = g.neutral.size() / 3, np = 1 + g.deltas.size();
        if (np < size_t(min_poses))
            fail("the mesh has " + std::to_string(np - 1) + " morph targets: at least " +
                 std::to_string(min_poses - 1) + " example poses besides the neutral are needed");
        if (nv > (size_t(1) << 22) || np > 4096 || nv * np > (size_t(1) << 27))
            fail("too large: " + std::to_string(nv) + " vertices × " + std::to_string(np) + " poses");
        snprintf(c->name, sizeof c->name, "%s", name);
        c->n_vertices = int(nv);
        c->n_poses = int(np);
        c->n_faces = int(g.faces.size());
        c->poses = static_cast<double *>(std::malloc(sizeof(double) * nv * 3 * np));
        c->pose_names = static_cast<char(*)[SF_NAME_LEN]>(std::calloc(np, SF_NAME_LEN));
        c->face_start = static_cast<int *>(std::malloc(sizeof(int) * (g.faces.size() + 1)));
        size_t corners = 0;
        for (const auto &f : g.faces)
            corners += f.size();
        c->face_vertices = static_cast<int *>(std::malloc(sizeof(int) * (corners + 1)));
        if (!c->poses || !c->pose_names || !c->face_start || !c->face_vertices)
            fail("out of memory", SF_ERR_NOMEM);
        for (size_t p = 0; p < np; p++)
            for (size_t i = 0; i < 3 * nv; i++) {
                double x = g.neutral[i] + (p ? g.deltas[p - 1][i] : 0.0);
                if (!std::isfinite(x) || std::fabs(x) > SF_MAX_COORD_CM)
                    fail("pose " + std::to_string(p) + ", vertex " + std::to_string(i / 3) +
                         ": a coordinate is not finite or lies beyond " +
                         std::to_string(int(SF_MAX_COORD_CM)) + " cm");
                c->poses[p * 3 * nv + i] = x;
            }
        std::snprintf(c->pose_names[0], SF_NAME_LEN, "neutral");
        for (size_t p = 1; p < np; p++)
            std::snprintf(c->pose_names[p], SF_NAME_LEN, "%s", g.names[p - 1].c_str());
        size_t at = 0;
        for (size_t f = 0; f < g.faces.size(); f++) {
            c->face_start[f] = int(at);
            for (int v : g.faces[f])
                c->face_vertices[at++] = v;
        }
        c->face_start[g.faces.size()] = int(at);
        if (g.uvs_everywhere && g.uvs.size() == 2 * nv) { // a mesh textured in part has none
            c->uvs = static_cast<float *>(std::malloc(sizeof(float) * 2 * nv));
            if (!c->uvs)
                fail("out of memory", SF_ERR_NOMEM);
            for (size_t i = 0; i < 2 * nv; i++) {
                if (!std::isfinite(g.uvs[i]) || std::fabs(g.uvs[i]) > 1e6)
                    fail("vertex " + std::to_string(i / 2) + ": a texture coordinate is not finite");
                c->uvs[i] = float(g.uvs[i]);
            }
        }
        if (!g.ranges.empty()) {
            c->target_range = static_cast<double *>(std::malloc(sizeof(double) * 2 * np));
            if (!c->target_range)
                fail("out of memory", SF_ERR_NOMEM);
            c->target_range[0] = 0.0, c->target_range[1] = 1.0; // the neutral's: unused
            std::memcpy(c->target_range + 2, g.ranges.data(), sizeof(double) * 2 * (np - 1));
        }
        return SF_OK;
    } catch (const failure &f) {
        sf_character_free(c);
        return sf_fail(err, f.code, "%s: %s", name, f.message.c_str());
    } catch (const std::bad_alloc &) {
        sf_character_free(c);
        return sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", name);
    } catch (const std::exception &x) {
        sf_character_free(c);
        return sf_fail(err, SF_ERR_FORMAT, "%s: not a readable glTF binary (%s)", name, x.what());
    }
}
