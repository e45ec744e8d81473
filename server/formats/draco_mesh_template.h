// The templated mesh writer behind sf_draco_encode (C++ only, internal to the
// Draco shim). For one connectivity and one set of options, Draco's mesh
// bitstream is a constant prefix (header, connectivity, attribute headers),
// the entropy-coded position corrections, and 25 bytes of per-pose numbers;
// the corrections' predictors are fixed by the connectivity too. A template
// learns all of that once from Draco's own output and then writes a pose's
// bitstream itself, byte for byte what Draco would write
// (draco_mesh_template.cpp says how, and what it checks).
#ifndef SF_DRACO_MESH_TEMPLATE_H
#define SF_DRACO_MESH_TEMPLATE_H

#include <draco/compression/encode.h>
#include <draco/core/encoder_buffer.h>
#include <draco/mesh/mesh.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "character.h"
#include "draco_codec.h"

struct sf_mesh_template; // immutable once learnt; shared by an encoder's clones

// What one encoder needs besides the shared template: scratch for a pose.
struct sf_mesh_writer {
    std::shared_ptr<const sf_mesh_template> t;
    std::vector<int32_t> quantised;
    std::vector<uint32_t> symbols;
};

// The template for c's connectivity and o, learnt through encoder (set up
// for mesh with o; its positions attribute is overwritten by the probes and
// the quantisation left as o says). nullptr if it cannot be learnt or
// Draco's output differs from it on any check pose: then Draco's encoder
// does every pose. Learnt once per encoder of a character; the others are
// clones sharing it (sf_draco_encoder_clone).
std::shared_ptr<const sf_mesh_template> sf_mesh_template_learn(const sf_character *c,
                                                               const sf_draco_opts &o,
                                                               draco::Mesh &mesh,
                                                               draco::PointAttribute *positions,
                                                               draco::Encoder &encoder);

// One pose's bitstream into out (cleared first) from the attribute's floats
// (n_vertices × 3, our vertex order). False (out unspecified) for a pose the
// template does not cover (a coordinate not finite): Draco's encoder then.
bool sf_mesh_template_write(sf_mesh_writer &w, const float *positions, draco::EncoderBuffer *out);

// False if a coordinate is not finite or an axis spans more than a float
// holds (Draco's encoder crashes on the latter: its grid becomes inf).
bool sf_draco_positions_encodable(const float *positions, int n_vertices);

#endif
