#pragma once
// Inside of a feeder barrel with an inlet opening under the hopper.
//
// The lateral surface of a cylinder (radius R) about axis_point + s * axis_dir,
// s in [s0, s1], as CylinderInside, minus a window: the points with s in [w0, w1] whose
// angle from the direction `up` (perpendicular to the axis) is at most half_angle. A
// hopper of width w over a barrel of radius R opens the angles |phi| <= asin(w / 2R):
// for w = 2R that is the whole upper half, phi up to 90 degrees.
//
// Closest point, for a query point p at axial position s, radial distance rho, angle phi:
//   * outside the window, the cylinder itself: distance R - rho (one-sided: negative
//     outside the barrel, reported at any depth), normal towards the axis;
//   * inside the window, the nearest point of the window's rim, a rectangle in (s, phi):
//     the straight edges phi = +-half_angle are lines parallel to the axis, nearest at
//     the same s; the arc edges s = w0 and s = w1 (where they are not the barrel's own
//     ends) are circles about the axis, nearest at the same phi. The rim is a thin edge,
//     so its distance is the Euclidean one, >= 0, with the normal from the edge to p.
//   * outside the barrel (rho > R) within the window's angle, axially past an arc edge
//     by less than rho - R: that arc edge, as just inside the window (the rim's shadow;
//     with the wall instead the distance would jump from +(rho - R) to -(rho - R) there).
// The rim keeps a sphere from slipping through the seam where the hopper walls meet the
// barrel, whatever the walls' resolution.
#include <cmath>

#include "dem/geometry/surface.hpp"

namespace dem::geom {

class InletBarrel {
 public:
  static Result<InletBarrel> make(const Vec3& axis_point, const Vec3& axis_dir, double radius, double s0,
                                  double s1, const Vec3& up, double window_s0, double window_s1,
                                  double half_angle);
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const;
  // Never: the window breaks the symmetry (the barrel does not turn anyway).
  bool is_axisymmetric_about(const Vec3&, const Vec3&) const { return false; }

  // True when the direction at angle phi from `up` (about the axis) at axial position s
  // lies in the opening; the same test query() makes.
  bool in_window(double s, double phi) const { return in_opening(s, std::cos(phi), 1.0); }
  double radius() const { return radius_; }
  // The barrel for pictures, its window left open.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

 private:
  // True when the point at axial position s, with components (a, b) along e1, e2 and
  // distance rho from the axis, looks out through the opening: s in the window and its
  // angle from `up` within the half-angle (cos phi = a / rho >= cos half_angle).
  bool in_opening(double s, double a, double rho) const {
    return s >= w0_ && s <= w1_ && a >= rho * cos_half_angle_;
  }

  Vec3 axis_point_ = Vec3::Zero();
  Vec3 axis_dir_ = Vec3::UnitX();
  Vec3 e1_ = Vec3::UnitZ();  // `up`, made perpendicular to the axis
  Vec3 e2_ = Vec3::UnitY();  // axis x e1
  double radius_ = 0;
  double s0_ = 0, s1_ = 0;
  double w0_ = 0, w1_ = 0;
  double half_angle_ = 0;
  double cos_half_angle_ = 1;
};

}  // namespace dem::geom
