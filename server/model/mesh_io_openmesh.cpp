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
#include <strings.h>
#include <algorithm>
#include <cctype>
#include <cstddef>
#include <cstdio>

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

// One face corner "v", "v/t", "v//n" or "v/t/n" at s: v a non-zero
// integer naming a vertex defined above (negative: counted back from the
// last). *end: just past the corner.
bool corner_valid(const char *s, long n_vertices, const char **end)
{
    char *e;
    long v = std::strtol(s, &e, 10);
    bool ok = e != s && (*e == '/' || *e == '\0' || std::isspace(static_cast<unsigned char>(*e)));
    while (*e && !std::isspace(static_cast<unsigned char>(*e)))
        e++;
    *end = e;
    return ok && (v > 0 ? v <= n_vertices : v < 0 && -v <= n_vertices);
}

bool is_key(const char *s, char key)
{
    return s[0] == key && (s[1] == '\0' || std::isspace(static_cast<unsigned char>(s[1])));
}

// OpenMesh's OBJ reader asserts (Debian builds it with assertions) on a
// face corner without a vertex index, e.g. "f /1 /2 /3", and warns and
// skips on an out-of-range one. A character's files are checked here
// first, so a bad face is an error naming its line, never an abort. One
// pass of plain C scanning: the files are loaded at start-up.
sf_code obj_faces_check(const char *path, sf_error *err)
{
    std::FILE *f = std::fopen(path, "r");
    if (!f)
        return SF_OK; // read_mesh reports it
    char *line = nullptr;
    size_t cap = 0;
    long n_vertices = 0, line_no = 0;
    sf_code rc = SF_OK;
    while (rc == SF_OK && getline(&line, &cap, f) >= 0) {
        line_no++;
        const char *s = line;
        while (std::isspace(static_cast<unsigned char>(*s)))
            s++;
        if (is_key(s, 'v')) {
            n_vertices++;
        } else if (is_key(s, 'f')) {
            int corners = 0;
            for (s++;; corners++) {
                while (std::isspace(static_cast<unsigned char>(*s)))
                    s++;
                if (!*s)
                    break;
                const char *start = s;
                if (!corner_valid(start, n_vertices, &s)) {
                    rc = sf_fail(err, SF_ERR_FORMAT, "%s:%ld: bad face corner \"%.*s\"", path,
                                 line_no, static_cast<int>(std::min<ptrdiff_t>(s - start, 32)),
                                 start);
                    break;
                }
            }
            if (rc == SF_OK && corners < 3)
                rc = sf_fail(err, SF_ERR_FORMAT, "%s:%ld: a face needs 3 corners", path, line_no);
        }
    }
    std::free(line);
    std::fclose(f);
    return rc;
}

bool has_obj_suffix(const char *path)
{
    size_t n = std::strlen(path);
    return n >= 4 && strcasecmp(path + n - 4, ".obj") == 0;
}

} // namespace

extern "C" sf_code sf_mesh_read(const char *path, sf_mesh *out, sf_error *err)
{
    std::memset(out, 0, sizeof *out);
    try {
        if (has_obj_suffix(path)) {
            sf_code rc = obj_faces_check(path, err);
            if (rc != SF_OK)
                return rc;
        }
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
