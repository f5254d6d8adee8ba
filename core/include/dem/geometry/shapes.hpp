#pragma once
// Analytic wall shapes: closest surface points to a query point in the shape's own body
// frame. Every shape is a plain value class (no virtual calls); query() is on the hot path
// (called per particle near a wall per time step), so it allocates nothing, rejects on a
// cheap bound first, and caps every loop with a named constant.
//
// Conventions shared by all shapes (see surface.hpp):
//   * query(p, max_distance, out) writes each surface point whose signed distance to p is
//     below max_distance and returns how many (at most kMaxSurfacePoints).
//   * p == point + distance * normal, with normal a unit vector. One-sided surfaces and
//     solids give a negative distance when p is behind / inside; two-sided thin surfaces
//     give distance >= 0 with the normal pointing to p's side.
//   * bounds() is the body-frame box of the surface (infinite extents stay at +-1e300).
//   * is_axisymmetric_about(point, dir) is true when rotating the shape about that axis
//     leaves its surface unchanged.
#include "dem/geometry/surface.hpp"

namespace dem::geom {

// Relative tolerance used when deciding whether two axes coincide or a direction is
// parallel to another (angles below ~1e-9 rad, offsets below 1e-9 of the shape size).
constexpr double kAxisTolerance = 1e-9;

// Closest point to p on triangle (a, b, c), found by Voronoi regions of the triangle's
// features (Ericson, Real-Time Collision Detection, 2005, section 5.1.5). `region` (if
// given) receives 0 when the point is interior to the face, 1..3 for edges ab, bc, ca and
// 4..6 for vertices a, b, c; a degenerate triangle still returns a point on it.
Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                               int* region = nullptr);

// One-sided infinite plane through `point`; distance = (p - point) . normal. A point
// behind the plane is reported at any depth (negative distance): the plane is a half-space
// wall, so whatever is behind it must be pushed back.
class Plane {
 public:
  static Result<Plane> make(const Vec3& point, const Vec3& normal);
  // Inline: planes are the commonest walls, queried for every nearby particle each step.
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
    const double d = (p - point_).dot(normal_);
    if (!(d < max_distance)) return 0;
    out[0].point = p - d * normal_;
    out[0].normal = normal_;
    out[0].distance = d;
    out[0].element = 0;
    return 1;
  }
  Aabb bounds() const;
  bool is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const;
  // Triangles of the surface for pictures (SurfaceTiling), appended to `out`.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

  const Vec3& point() const { return point_; }
  const Vec3& normal() const { return normal_; }

 private:
  Vec3 point_ = Vec3::Zero();
  Vec3 normal_ = Vec3::UnitZ();
};

// Flat two-sided disk (or annulus when inner_radius > 0) centred at `center` in the plane
// with normal `normal`. The closest point may lie on the outer or inner rim.
class Disk {
 public:
  static Result<Disk> make(const Vec3& center, const Vec3& normal, double radius,
                           double inner_radius = 0.0);
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const;
  bool is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const;
  // Triangles of the surface for pictures (SurfaceTiling), appended to `out`.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

 private:
  Vec3 center_ = Vec3::Zero();
  Vec3 normal_ = Vec3::UnitZ();
  double radius_ = 0;
  double inner_radius_ = 0;
};

// The lateral surface of a cylinder about the line axis_point + s * axis_dir, s in
// [s0, s1], one-sided. The ends are open: a point with s outside [s0, s1] has no contact
// (close them with Disks if needed; open ends keep a cylinder plus a cap Disk from
// reporting the same rim twice).
//  - kInside, the inside of a barrel: particles live inside, distance = radius − radial
//    distance (negative outside the barrel, reported at any depth);
//  - kOutside, the outside of a shaft: distance = radial distance − radius (negative
//    inside the shaft).
enum class CylinderSide { kInside, kOutside };

template <CylinderSide kSide>
class Cylinder {
 public:
  static Result<Cylinder> make(const Vec3& axis_point, const Vec3& axis_dir, double radius, double s0, double s1);
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const;
  bool is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const;
  // Triangles of the surface for pictures (SurfaceTiling), appended to `out`.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

 private:
  Vec3 axis_point_ = Vec3::Zero();
  Vec3 axis_dir_ = Vec3::UnitX();
  double radius_ = 0;
  double s0_ = 0;
  double s1_ = 0;
};

using CylinderInside = Cylinder<CylinderSide::kInside>;    // a barrel
using CylinderOutside = Cylinder<CylinderSide::kOutside>;  // a shaft

// Truncated conical shell (funnel) about axis_point + s * axis_dir between s0 < s1 with
// radii radius0 at s0 and radius1 at s1. Two-sided thin shell; the closest point may lie on
// either rim circle. radius0 == radius1 gives a two-sided tube.
class Cone {
 public:
  static Result<Cone> make(const Vec3& axis_point, const Vec3& axis_dir, double s0, double radius0,
                           double s1, double radius1);
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const;
  bool is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const;
  // Triangles of the surface for pictures (SurfaceTiling), appended to `out`.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

 private:
  Vec3 axis_point_ = Vec3::Zero();
  Vec3 axis_dir_ = Vec3::UnitZ();
  double s0_ = 0, r0_ = 0, s1_ = 0, r1_ = 0;
  double r_max_ = 0;
};

// Rectangular funnel: four sloped planar trapezoids joining a bottom rectangle
// (lx0 x ly0, centred at center_bottom, in the plane z = center_bottom.z) to a top
// rectangle (lx1 x ly1) at height h above it; axis +z. Two-sided thin faces.
// element = face index: 0 = +x face, 1 = -x face, 2 = +y face, 3 = -y face.
class BoxHopper {
 public:
  static Result<BoxHopper> make(const Vec3& center_bottom, double lx0, double ly0, double lx1,
                                double ly1, double height);
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const;
  bool is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const;
  // Triangles of the surface for pictures (SurfaceTiling), appended to `out`.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

  static constexpr int kFaceCount = 4;
  // Corner k (0..3, going round the trapezoid) of face f.
  const Vec3& corner(int face, int k) const { return corners_[face][k]; }
  // Unit normal of face f pointing out of the hopper.
  const Vec3& face_normal(int face) const { return face_normal_[face]; }

 private:
  Vec3 corners_[kFaceCount][4];
  Vec3 face_normal_[kFaceCount];  // unit, pointing out of the hopper
  double face_offset_[kFaceCount] = {};  // face plane: face_normal . x = face_offset
  Aabb box_;
};

// Helicoidal screw flight with axial thickness on a shaft; axis = body +x.
//   mid-surface of the flight: x = c * (phi - phase) + k * pitch, phi = atan2(z, y),
//   c = handedness * pitch / (2 pi), k integer;
//   solid: r = sqrt(y^2 + z^2) in [shaft_radius, outer_radius], x in [x0, x1], axial
//   offset from the nearest mid-surface within +-thickness/2.
// Surface reported: the two helicoidal faces (element 0 = face at +thickness/2, element 1 =
// face at -thickness/2) and the outer rim band r = outer_radius (element 2). The inner edge
// is buried in the shaft and is not reported. Ends: the flight simply stops at x0 and x1;
// the cut faces are not modelled, so a point with x outside [x0, x1] has no contact and a
// closest point that would lie outside [x0, x1] is dropped.
// Normals point out of the solid; distance is negative inside the solid (then only the
// closest feature is reported). Outside, each face contributes one contact per local
// minimum of the distance (one per turn it is near, at most 4); a point in the gap between
// two turns can touch both neighbouring faces.
class ScrewFlight {
 public:
  static Result<ScrewFlight> make(double x0, double x1, double shaft_radius, double outer_radius,
                                  double pitch, double thickness, int handedness,
                                  double phase = 0.0);
  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  // Same contract and results as query(), always by the robust search (each face's window
  // sampled, then refined). query() falls back to it where its fast path cannot certify
  // an answer; exposed so that tests and benchmarks can compare the two.
  int query_reference(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const;
  bool is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const;
  // Triangles of the surface for pictures (SurfaceTiling), appended to `out`.
  void append_triangles(const SurfaceTiling& tiling, std::vector<Triangle>& out) const;

  // dx/dphi of the flight surface in the body frame: c = handedness * pitch / (2 pi).
  // When the body turns by +alpha about +x, the flight surface seen at a fixed world angle
  // moves by -c * alpha along x (the body-frame angle there drops by alpha).
  double axial_advance_per_radian() const { return c_; }

  // Signed axial offset of p from the nearest mid-surface, in [-pitch/2, pitch/2).
  double axial_offset(const Vec3& p) const;
  // True when p is inside the solid flight (ends and radii included).
  bool contains(const Vec3& p) const;

  double x0() const { return x0_; }
  double x1() const { return x1_; }
  double shaft_radius() const { return r_s_; }
  double outer_radius() const { return r_o_; }
  double pitch() const { return pitch_; }
  double thickness() const { return t_; }
  int handedness() const { return hand_; }
  double phase() const { return phase_; }

 private:
  static constexpr int kMaxHitsPerFace = 4;
  struct FaceHit {
    double dist2;
    Vec3 point;
    bool on_rim_edge;
  };
  // Local minima of the squared distance from p to one helicoidal face (offset `face_dx`
  // from the mid-surface) with squared distance below limit2; returns how many.
  int face_minima(const Vec3& p, double rho, double theta, double face_dx, double window,
                  double limit2, FaceHit hits[], int max_hits) const;
  // Fast path for one face: the single local minimum of the squared distance that can lie
  // below limit2 = window^2, by bracketed Newton from the analytic guess. u = axial offset of
  // p from the face's nearest sheet, reduced to about [-pitch/2, pitch/2]. Returns the
  // number of hits written (0 or 1), or -1 when it cannot certify its answer (the caller
  // then uses face_minima).
  int face_minimum_fast(const Vec3& p, double rho, double u, double window, double limit2,
                        FaceHit* hit) const;
  // Assembles the contacts from the face hits and the rim band (shared by both paths).
  int assemble(const Vec3& p, double rho, double offset, bool inside, double max_distance,
               const FaceHit hits[2][kMaxHitsPerFace], const int count[2], SurfacePoint out[kMaxSurfacePoints]) const;

  double x0_ = 0, x1_ = 0, r_s_ = 0, r_o_ = 0, pitch_ = 0, t_ = 0, phase_ = 0;
  int hand_ = 1;
  double c_ = 0;
};

}  // namespace dem::geom
