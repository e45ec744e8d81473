#include "draco_glb.h"

#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <jansson.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

namespace {

uint32_t le32(const unsigned char *p) { return p[0] | p[1] << 8 | p[2] << 16 | uint32_t(p[3]) << 24; }

void put32(std::vector<unsigned char> &out, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        out.push_back(static_cast<unsigned char>(v >> (8 * i)));
}

// The bytes an accessor's view starts at (dense, tightly packed only).
const unsigned char *view_bytes(json_t *doc, const std::vector<unsigned char> &bin, json_t *acc)
{
    json_t *views = json_object_get(doc, "bufferViews");
    json_t *v = json_array_get(views, (size_t)json_integer_value(json_object_get(acc, "bufferView")));
    size_t off = (size_t)json_integer_value(json_object_get(v, "byteOffset")) +
                 (size_t)json_integer_value(json_object_get(acc, "byteOffset"));
    return off < bin.size() ? bin.data() + off : nullptr;
}

} // namespace

extern "C" unsigned char *tu_draco_glb(const unsigned char *glb, size_t n, int bits, size_t *out_n)
{
    if (n < 28 || le32(glb) != 0x46546C67u)
        return nullptr;
    size_t jl = le32(glb + 12);
    json_t *doc = json_loadb(reinterpret_cast<const char *>(glb + 20), jl, 0, nullptr);
    if (!doc || 20 + jl + 8 > n)
        return nullptr;
    std::vector<unsigned char> bin(glb + 28 + jl, glb + 28 + jl + le32(glb + 20 + jl));
    json_t *prim = json_array_get(json_object_get(json_array_get(json_object_get(doc, "meshes"), 0),
                                                  "primitives"), 0);
    json_t *accs = json_object_get(doc, "accessors");
    json_t *pa = json_array_get(accs, (size_t)json_integer_value(
                                          json_object_get(json_object_get(prim, "attributes"), "POSITION")));
    json_t *ia = json_array_get(accs, (size_t)json_integer_value(json_object_get(prim, "indices")));
    if (!pa || !ia || json_integer_value(json_object_get(pa, "componentType")) != 5126) {
        json_decref(doc);
        return nullptr;
    }
    size_t nv = (size_t)json_integer_value(json_object_get(pa, "count"));
    size_t ni = (size_t)json_integer_value(json_object_get(ia, "count"));
    int itype = (int)json_integer_value(json_object_get(ia, "componentType"));
    const unsigned char *pos = view_bytes(doc, bin, pa), *idx = view_bytes(doc, bin, ia);
    // The mesh as Draco holds it: point i is vertex i, face f the triangle f.
    draco::Mesh mesh;
    mesh.set_num_points(uint32_t(nv));
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, 12, 0);
    int att = mesh.AddAttribute(ga, true, uint32_t(nv));
    for (size_t i = 0; i < nv; i++)
        mesh.attribute(att)->SetAttributeValue(draco::AttributeValueIndex(uint32_t(i)), pos + 12 * i);
    // TEXCOORD_0 (float VEC2), where the primitive has it, into the same buffer.
    json_t *tc = json_object_get(json_object_get(prim, "attributes"), "TEXCOORD_0");
    json_t *ta = tc ? json_array_get(accs, (size_t)json_integer_value(tc)) : nullptr;
    int tatt = -1;
    if (ta && json_integer_value(json_object_get(ta, "componentType")) == 5126) {
        const unsigned char *uv = view_bytes(doc, bin, ta);
        draco::GeometryAttribute gt;
        gt.Init(draco::GeometryAttribute::TEX_COORD, nullptr, 2, draco::DT_FLOAT32, false, 8, 0);
        tatt = mesh.AddAttribute(gt, true, uint32_t(nv));
        for (size_t i = 0; i < nv; i++)
            mesh.attribute(tatt)->SetAttributeValue(draco::AttributeValueIndex(uint32_t(i)), uv + 8 * i);
    }
    for (size_t t = 0; t + 2 < ni; t += 3) {
        draco::Mesh::Face f;
        for (int k = 0; k < 3; k++) {
            size_t at = t + size_t(k);
            uint32_t v = itype == 5125 ? le32(idx + 4 * at)
                         : itype == 5123 ? uint32_t(idx[2 * at] | idx[2 * at + 1] << 8)
                                         : idx[at];
            f[k] = draco::PointIndex(v);
        }
        mesh.AddFace(f);
    }
    draco::Encoder enc;
    enc.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
    if (bits > 0)
        enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, bits);
    draco::EncoderBuffer out;
    if (!enc.EncodeMeshToBuffer(mesh, &out).ok()) {
        json_decref(doc);
        return nullptr;
    }
    // Appended as a new view; the two accessors lose theirs (the decoder's now).
    while (bin.size() % 4)
        bin.push_back(0);
    size_t at = bin.size();
    bin.insert(bin.end(), out.data(), out.data() + out.size());
    while (bin.size() % 4)
        bin.push_back(0);
    json_t *views = json_object_get(doc, "bufferViews");
    json_array_append_new(views, json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset",
                                           (json_int_t)at, "byteLength", (json_int_t)out.size()));
    json_object_del(pa, "bufferView");
    json_object_del(pa, "byteOffset");
    json_object_del(ia, "bufferView");
    json_object_del(ia, "byteOffset");
    json_t *ext_attrs = json_pack("{s:i}", "POSITION", mesh.attribute(att)->unique_id());
    if (tatt >= 0) {
        json_object_del(ta, "bufferView");
        json_object_del(ta, "byteOffset");
        json_object_set_new(ext_attrs, "TEXCOORD_0", json_integer(mesh.attribute(tatt)->unique_id()));
    }
    json_object_set_new(prim, "extensions",
                        json_pack("{s:{s:I, s:o}}", "KHR_draco_mesh_compression", "bufferView",
                                  (json_int_t)json_array_size(views) - 1, "attributes", ext_attrs));
    json_object_set_new(doc, "extensionsUsed", json_pack("[s]", "KHR_draco_mesh_compression"));
    json_object_set_new(doc, "extensionsRequired", json_pack("[s]", "KHR_draco_mesh_compression"));
    json_object_set_new(json_array_get(json_object_get(doc, "buffers"), 0), "byteLength",
                        json_integer((json_int_t)bin.size()));
    char *text = json_dumps(doc, JSON_COMPACT);
    json_decref(doc);
    if (!text)
        return nullptr;
    std::vector<unsigned char> js(text, text + std::strlen(text));
    std::free(text);
    while (js.size() % 4)
        js.push_back(' ');
    std::vector<unsigned char> file;
    put32(file, 0x46546C67u);
    put32(file, 2);
    put32(file, uint32_t(12 + 8 + js.size() + 8 + bin.size()));
    put32(file, uint32_t(js.size()));
    put32(file, 0x4E4F534Au);
    file.insert(file.end(), js.begin(), js.end());
    put32(file, uint32_t(bin.size()));
    put32(file, 0x004E4942u);
    file.insert(file.end(), bin.begin(), bin.end());
    unsigned char *copy = static_cast<unsigned char *>(std::malloc(file.size()));
    if (copy)
        std::memcpy(copy, file.data(), file.size());
    *out_n = file.size();
    return copy;
}
