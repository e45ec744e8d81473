// Draco shim, mesh codec: whole meshes encoded (by Draco's encoder or the
// templated writer of draco_mesh_template.cpp) and decoded for the C code;
// the pose stream is draco_pose_stream.cpp. Nothing of Draco (or C++
// exceptions) crosses this file's boundary.
#include "draco_codec.h"
#include "draco_internal.h"
#include "draco_mesh_template.h"

#include <draco/attributes/attribute_quantization_transform.h>
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/core/quantization_utils.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <memory>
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

// The point set, its position attribute and Draco's encoder for o; the
// faces are the caller's to add.
static bool encoder_setup(sf_draco_encoder *e, int n_vertices, const sf_draco_opts *o, sf_error *err)
{
    e->n_vertices = n_vertices;
    e->position_bits = o->position_bits;
    e->opts = *o;
    if (!(e->positions = sf_draco_add_positions(&e->mesh, n_vertices, err)))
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
    if (!sf_draco_opts_valid(o, err))
        return nullptr;
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_draco_encoder * {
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
    });
}

extern "C" sf_draco_encoder *sf_draco_encoder_clone(const sf_draco_encoder *from, sf_error *err)
{
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_draco_encoder * {
        std::unique_ptr<sf_draco_encoder> e(new sf_draco_encoder);
        if (!encoder_setup(e.get(), from->n_vertices, &from->opts, err))
            return nullptr;
        for (draco::FaceIndex f(0); f < from->mesh.num_faces(); ++f)
            e->mesh.AddFace(from->mesh.face(f));
        e->used = from->used;
        e->writer.t = from->writer.t; // immutable: shared, not copied
        return e.release();
    });
}

extern "C" sf_code sf_draco_encode(sf_draco_encoder *e, const double *vertices,
                                   const unsigned char **data, size_t *size, sf_error *err)
{
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_code {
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
    });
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
    return sf_draco_guarded(err, SF_ERR_NOMEM, [&]() -> sf_code {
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
    });
}

extern "C" sf_code sf_draco_decode(const unsigned char *data, size_t size, int *n_vertices,
                                   float **positions, int *n_triangles, int **triangles,
                                   sf_error *err)
{
    *positions = nullptr;
    *triangles = nullptr;
    sf_code rc = sf_draco_guarded(err, SF_ERR_FORMAT, [&]() -> sf_code {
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
        if (!*positions || !*triangles)
            return sf_fail(err, SF_ERR_NOMEM, "Draco: out of memory");
        for (draco::PointIndex i(0); i < m.num_points(); ++i)
            pa->GetMappedValue(i, *positions + 3 * i.value());
        for (draco::FaceIndex f(0); f < m.num_faces(); ++f)
            for (int k = 0; k < 3; k++)
                (*triangles)[3 * f.value() + k] = static_cast<int>(m.face(f)[k].value());
        return SF_OK;
    });
    if (rc != SF_OK) { // nothing for the caller to free on any failure
        std::free(*positions);
        std::free(*triangles);
        *positions = nullptr;
        *triangles = nullptr;
    }
    return rc;
}

