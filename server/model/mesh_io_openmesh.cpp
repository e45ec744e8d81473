// OpenMesh shim: reads a mesh into plain arrays for the C library. Nothing of
// OpenMesh (or C++ exceptions) crosses this file's boundary.
#include "mesh_io.h"

// OpenMesh's VectorT default constructor leaves its storage uninitialised on
// purpose; GCC 12 flags the property containers that copy such values.
// (clang, for the fuzz build, has no such warning.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>

#include <cstdlib>
#include <cstring>
#include <exception>

namespace {

struct DoubleTraits : public OpenMesh::DefaultTraits {
    typedef OpenMesh::Vec3d Point;
};
typedef OpenMesh::PolyMesh_ArrayKernelT<DoubleTraits> Mesh;

sf_code copy_out(const Mesh &m, sf_mesh *out, sf_error *err)
{
    out->n_vertices = static_cast<int>(m.n_vertices());
    out->n_faces = static_cast<int>(m.n_faces());
    size_t corners = 0;
    for (auto f : m.faces())
        corners += m.valence(f);
    out->positions = static_cast<double *>(std::malloc(sizeof(double) * 3 * (m.n_vertices() + 1)));
    out->face_start = static_cast<int *>(std::malloc(sizeof(int) * (m.n_faces() + 1)));
    out->face_vertices = static_cast<int *>(std::malloc(sizeof(int) * (corners + 1)));
    if (!out->positions || !out->face_start || !out->face_vertices)
        return sf_fail(err, SF_ERR_NOMEM, "mesh: out of memory");
    for (auto v : m.vertices()) {
        const Mesh::Point &p = m.point(v);
        for (int j = 0; j < 3; j++)
            out->positions[3 * v.idx() + j] = p[j];
    }
    size_t k = 0;
    for (auto f : m.faces()) {
        out->face_start[f.idx()] = static_cast<int>(k);
        for (auto v : m.fv_range(f))
            out->face_vertices[k++] = v.idx();
    }
    out->face_start[m.n_faces()] = static_cast<int>(k);
    return SF_OK;
}

} // namespace

extern "C" sf_code sf_mesh_read(const char *path, sf_mesh *out, sf_error *err)
{
    std::memset(out, 0, sizeof *out);
    try {
        Mesh m;
        OpenMesh::IO::Options opt;
        if (!OpenMesh::IO::read_mesh(m, path, opt))
            return sf_fail(err, SF_ERR_FORMAT, "%s: not a readable mesh", path);
        sf_code rc = copy_out(m, out, err);
        if (rc != SF_OK)
            sf_mesh_free(out);
        return rc;
    } catch (const std::exception &e) {
        sf_mesh_free(out);
        return sf_fail(err, SF_ERR_FORMAT, "%s: %s", path, e.what());
    } catch (...) {
        sf_mesh_free(out);
        return sf_fail(err, SF_ERR_FORMAT, "%s: mesh reader failed", path);
    }
}

extern "C" void sf_mesh_free(sf_mesh *mesh)
{
    std::free(mesh->positions);
    std::free(mesh->face_start);
    std::free(mesh->face_vertices);
    std::memset(mesh, 0, sizeof *mesh);
}
