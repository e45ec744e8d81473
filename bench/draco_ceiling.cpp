// sketchface-draco-ceiling: Draco's own encode time for one posed mesh, through
// its C++ API with one draco::Encoder reused (the physical ceiling for a Draco
// reply), as a triangle mesh (edgebreaker) and as a sequential point cloud.
// Not our shim: a second, minimal use of Draco, so the server's encode time can
// be compared with what the codec itself costs. Beside it, our templated
// writer (sf_draco_encode, draco_mesh_template.cpp) on the same pose: its
// time, and whether its bytes are Draco's (they must be).
//   sketchface-draco-ceiling CHARACTER_DIR [POSED.raw] [REPEATS] [BITS] [SPEED]
// POSED.raw: little-endian float32 x, y, z per vertex in OBJ order (the
// server's application/octet-stream reply); default: the neutral. Prints one
// JSON line.
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <draco/point_cloud/point_cloud.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <cstring>

extern "C" {
#include "character.h"
}
#include "draco_codec.h"

static double median_ms(std::vector<double> t)
{
    std::sort(t.begin(), t.end());
    return t[t.size() / 2] * 1e3;
}

template <class Encode>
static double time_encodes(int repeats, Encode encode)
{
    std::vector<double> t;
    for (int r = 0; r < repeats; r++) {
        auto t0 = std::chrono::steady_clock::now();
        encode();
        t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    return median_ms(t);
}

// One encode each, by name, so that callgrind can count them alone:
//   valgrind --tool=callgrind --toggle-collect='draco_mesh_encode*' (or
//   'templated_mesh_encode*') sketchface-draco-ceiling CHARACTER_DIR "" 5
__attribute__((noinline)) static bool draco_mesh_encode(draco::Encoder &e, const draco::Mesh &m,
                                                        draco::EncoderBuffer *out)
{
    out->Clear();
    return e.EncodeMeshToBuffer(m, out).ok();
}

__attribute__((noinline)) static bool templated_mesh_encode(sf_draco_encoder *e, const double *v,
                                                            const unsigned char **data, size_t *size)
{
    return sf_draco_encode(e, v, data, size, nullptr) == SF_OK;
}

static int add_positions(draco::PointCloud &pc, const std::vector<float> &xyz, int n)
{
    pc.set_num_points(n);
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
            sizeof(float) * 3, 0);
    int id = pc.AddAttribute(ga, true, n);
    draco::PointAttribute *a = pc.attribute(id);
    for (int v = 0; v < n; v++)
        a->SetAttributeValue(draco::AttributeValueIndex(v), &xyz[3 * (size_t)v]);
    return id;
}

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 6) {
        std::fprintf(stderr, "usage: sketchface-draco-ceiling CHARACTER_DIR [POSED.raw] [REPEATS] "
                             "[BITS] [SPEED]\n");
        return 2;
    }
    sf_character c;
    sf_error err = {};
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        std::fprintf(stderr, "sketchface-draco-ceiling: %s\n", err.message);
        return 1;
    }
    const int n = c.n_vertices;
    int repeats = argc > 3 ? std::atoi(argv[3]) : 50;
    int bits = argc > 4 ? std::atoi(argv[4]) : 14, speed = argc > 5 ? std::atoi(argv[5]) : 5;
    if (repeats < 1)
        repeats = 1;
    std::vector<float> xyz(3 * (size_t)n);
    if (argc > 2 && argv[2][0]) {
        FILE *f = std::fopen(argv[2], "rb");
        if (!f || std::fread(xyz.data(), sizeof(float), xyz.size(), f) != xyz.size()) {
            std::fprintf(stderr, "sketchface-draco-ceiling: %s: not %d float32 vertices\n",
                         argv[2], n);
            return 1;
        }
        std::fclose(f);
    } else {
        for (size_t i = 0; i < xyz.size(); i++)
            xyz[i] = (float)c.poses[i];
    }

    draco::Mesh mesh;
    add_positions(mesh, xyz, n);
    for (int f = 0; f < c.n_faces; f++) {
        const int *v = c.face_vertices + c.face_start[f];
        int k_n = c.face_start[f + 1] - c.face_start[f];
        for (int k = 1; k + 1 < k_n; k++) // quads fanned into triangles, as the server does
            mesh.AddFace({draco::PointIndex(v[0]), draco::PointIndex(v[k]),
                          draco::PointIndex(v[k + 1])});
    }
    draco::PointCloud cloud;
    add_positions(cloud, xyz, n);

    draco::Encoder mesh_encoder, cloud_encoder;
    mesh_encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, bits);
    mesh_encoder.SetSpeedOptions(speed, speed);
    mesh_encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
    cloud_encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, bits);
    cloud_encoder.SetSpeedOptions(speed, speed);
    cloud_encoder.SetEncodingMethod(draco::POINT_CLOUD_SEQUENTIAL_ENCODING);

    draco::EncoderBuffer buffer;
    bool ok = true;
    size_t mesh_bytes = 0, cloud_bytes = 0;
    double mesh_ms = time_encodes(repeats, [&] {
        ok &= draco_mesh_encode(mesh_encoder, mesh, &buffer);
        mesh_bytes = buffer.size();
    });
    double cloud_ms = time_encodes(repeats, [&] {
        buffer.Clear();
        ok &= cloud_encoder.EncodePointCloudToBuffer(cloud, &buffer).ok();
        cloud_bytes = buffer.size();
    });
    // Draco's bytes of the mesh, to hold ours to.
    buffer.Clear();
    ok &= mesh_encoder.EncodeMeshToBuffer(mesh, &buffer).ok();
    std::vector<unsigned char> draco_bytes(buffer.data(), buffer.data() + buffer.size());
    std::vector<double> posed(xyz.begin(), xyz.end());
    sf_draco_opts o = {};
    o.position_bits = bits;
    o.speed = speed;
    sf_draco_encoder *ours = sf_draco_encoder_new(&c, &o, &err);
    size_t ours_bytes = 0;
    const unsigned char *data = nullptr;
    double ours_ms = ours ? time_encodes(repeats, [&] {
        ok &= templated_mesh_encode(ours, posed.data(), &data, &ours_bytes);
    }) : 0;
    // Held to Draco's bytes once, outside the timed encodes.
    bool identical = data && ours_bytes == draco_bytes.size() &&
                     std::memcmp(data, draco_bytes.data(), ours_bytes) == 0;
    if (!ok || !ours) {
        std::fprintf(stderr, "sketchface-draco-ceiling: Draco refused to encode\n");
        return 1;
    }
    std::printf("{\"character\":\"%s\",\"vertices\":%d,\"triangles\":%d,\"bits\":%d,\"speed\":%d,"
                "\"repeats\":%d,\"mesh_edgebreaker\":{\"bytes\":%zu,\"encode_ms\":%.3f},"
                "\"point_cloud_sequential\":{\"bytes\":%zu,\"encode_ms\":%.3f},"
                "\"mesh_templated\":{\"templated\":%d,\"identical\":%s,\"bytes\":%zu,"
                "\"encode_ms\":%.3f}}\n",
                c.name, n, (int)mesh.num_faces(), bits, speed, repeats, mesh_bytes, mesh_ms,
                cloud_bytes, cloud_ms, sf_draco_templated(ours), identical ? "true" : "false",
                ours_bytes, ours_ms);
    sf_draco_encoder_free(ours);
    sf_character_free(&c);
    return 0;
}
