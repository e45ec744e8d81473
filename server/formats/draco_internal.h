// What the two halves of the Draco shim share (C++ only, not installed): the
// mesh codec (draco_codec.cpp) and the pose stream (draco_pose_stream.cpp).
// The public interface of both is draco_codec.h.
#ifndef SF_DRACO_INTERNAL_H
#define SF_DRACO_INTERNAL_H

#include <draco/attributes/geometry_attribute.h>
#include <draco/attributes/point_attribute.h>
#include <draco/point_cloud/point_cloud.h>

#include <exception>
#include <type_traits>

#include "draco_codec.h"
#include "sf_error.h"

// Run f, the body of an extern "C" entry point, so that no C++ exception
// reaches the C caller: one (Draco's, or std::bad_alloc) becomes code in err
// with its what(). f returns an sf_code or a pointer; on an exception the
// entry point returns that code, or nullptr.
template <class F>
auto sf_draco_guarded(sf_error *err, sf_code code, F &&f) -> decltype(f())
{
    try {
        return f();
    } catch (const std::exception &ex) {
        sf_code rc = sf_fail(err, code, "Draco: %s", ex.what());
        if constexpr (std::is_pointer_v<decltype(f())>) {
            (void)rc;
            return nullptr;
        } else {
            return rc;
        }
    }
}

// The options the mesh encoder and the stream both accept; false, with err
// set, for others.
static inline bool sf_draco_opts_valid(const sf_draco_opts *o, sf_error *err)
{
    if (o->position_bits < 1 || o->position_bits > 30 || o->speed < 0 || o->speed > 10) {
        sf_fail(err, SF_ERR_INVALID, "Draco: position bits must be 1-30 and speed 0-10");
        return false;
    }
    return true;
}

// n points with a float32 xyz position attribute each (a mesh's vertices or
// the stream's point cloud); NULL, with err set, if Draco cannot add it.
static inline draco::PointAttribute *sf_draco_add_positions(draco::PointCloud *pc, int n,
                                                            sf_error *err)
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

#endif
