#pragma once
// Interface every wall shape implements: the closest points of its surface to a query
// point, in the shape's own (body) frame. Motion (rotation about an axis) is applied
// outside, by transforming the query point into the body frame; shapes never move.
#include <array>
#include <vector>

#include "dem/types.hpp"

namespace dem::geom {

// One closest surface point to a query point p.
struct SurfacePoint {
  Vec3 point = Vec3::Zero();   // closest point on the surface, body frame
  Vec3 normal = Vec3::Zero();  // unit vector from the surface towards p (the direction a
                               // sphere centred at p is pushed)
  double distance = 0;         // signed distance from the surface to p along `normal`;
                               // negative when p lies behind a one-sided surface or inside
                               // a solid (the sphere is then pushed back out)
  int element = 0;             // which face/triangle/feature; keys contact history
};

// Axis-aligned bounding box in the body frame.
struct Aabb {
  Vec3 lo = Vec3::Constant(-1e300);
  Vec3 hi = Vec3::Constant(1e300);
};

using Triangle = std::array<Vec3, 3>;

// How a shape is cut into triangles for pictures (snapshots for ParaView), never for
// contacts: edges about `edge` long (each shape caps its counts), and the box that
// bounds an unbounded shape (a plane) in the picture.
struct SurfaceTiling {
  double edge = 4e-3;
  Aabb clip{Vec3::Constant(-0.5), Vec3::Constant(0.5)};
};

// Upper bound on how many surface points one query may return (a sphere in the corner
// of a box hopper touches three faces; a mesh corner a few triangles).
constexpr int kMaxSurfacePoints = 8;

}  // namespace dem::geom
