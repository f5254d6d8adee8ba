#include "dem/geometry/shapes.hpp"

#include <algorithm>
#include <cmath>

namespace dem::geom {

namespace {

bool is_finite(const Vec3& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

// Validates a direction and returns it normalised.
Result<Vec3> unit_direction(const Vec3& v, const char* field) {
  if (!is_finite(v) || v.norm() < 1e-300 || !std::isfinite(v.norm())) {
    return invalid_argument(field, "must be a finite, non-zero direction vector");
  }
  return Vec3(v.normalized());
}

Status finite_point(const Vec3& v, const char* field) {
  if (!is_finite(v)) return invalid_argument(field, "must have finite coordinates (metres)");
  return Status::Ok();
}

// Some unit vector perpendicular to unit vector e: used when the query point sits exactly on
// the axis, where every radial direction is equally close.
Vec3 any_perpendicular(const Vec3& e) {
  const Vec3 helper = std::abs(e.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  return e.cross(helper).normalized();
}

bool parallel(const Vec3& unit_a, const Vec3& b) {
  const double nb = b.norm();
  if (!(nb > 0) || !std::isfinite(nb)) return false;
  return unit_a.cross(b / nb).norm() <= kAxisTolerance;
}

// True when the line (point, dir) coincides with the shape's axis (axis_point, unit axis_dir);
// `size` sets the absolute scale of the offset tolerance.
bool same_axis(const Vec3& axis_point, const Vec3& axis_dir, const Vec3& point, const Vec3& dir,
               double size) {
  if (!is_finite(point) || !parallel(axis_dir, dir)) return false;
  const Vec3 v = point - axis_point;
  const Vec3 off = v - v.dot(axis_dir) * axis_dir;
  return off.norm() <= kAxisTolerance * std::max(size, 1e-3);
}

// Bounding box of a circle of radius r centred at c in the plane with unit normal n: along
// axis i the circle reaches r * sqrt(1 - n_i^2) (the length of e_i's projection on the plane).
void grow_by_circle(Aabb& box, const Vec3& c, const Vec3& n, double r) {
  for (int i = 0; i < 3; ++i) {
    const double ext = r * std::sqrt(std::max(0.0, 1.0 - n[i] * n[i]));
    box.lo[i] = std::min(box.lo[i], c[i] - ext);
    box.hi[i] = std::max(box.hi[i], c[i] + ext);
  }
}

Aabb empty_box() {
  Aabb b;
  b.lo = Vec3::Constant(1e300);
  b.hi = Vec3::Constant(-1e300);
  return b;
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Closest point on a triangle.
// The plane of the triangle is split into seven Voronoi regions: three vertex regions,
// three edge regions and the face. Writing p - a etc. in terms of the edge vectors
// ab = b - a and ac = c - a, each region test is a sign test on dot products:
//   vertex a   : p projects "before" a on both ab and ac            (d1 <= 0, d2 <= 0)
//   vertex b/c : likewise seen from b / c
//   edge ab    : between a and b along ab, and outside the face across ab; the last test
//                is the sign of the (unnormalised) barycentric coordinate of c,
//                vc = d1*d4 - d3*d2 (the triple product n . ((a-p) x (b-p)) written with
//                dot products only, via Lagrange's identity)
//   edge ca/bc : the same with vb, va
//   face       : all barycentric coordinates positive; the point is a + v ab + w ac with
//                v = vb / (va + vb + vc), w = vc / (va + vb + vc).
// Reference: C. Ericson, Real-Time Collision Detection (2005), section 5.1.5.
Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                               int* region) {
  int reg = 0;
  Vec3 q;
  const Vec3 ab = b - a;
  const Vec3 ac = c - a;
  const Vec3 ap = p - a;
  const double d1 = ab.dot(ap);
  const double d2 = ac.dot(ap);
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp);
  const double d4 = ac.dot(bp);
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp);
  const double d6 = ac.dot(cp);
  const double vc = d1 * d4 - d3 * d2;
  const double vb = d5 * d2 - d1 * d6;
  const double va = d3 * d6 - d5 * d4;
  if (d1 <= 0 && d2 <= 0) {
    reg = 4;
    q = a;
  } else if (d3 >= 0 && d4 <= d3) {
    reg = 5;
    q = b;
  } else if (d6 >= 0 && d5 <= d6) {
    reg = 6;
    q = c;
  } else if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 - d3 > 0) {
    reg = 1;
    q = a + (d1 / (d1 - d3)) * ab;
  } else if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 - d6 > 0) {
    reg = 3;
    q = a + (d2 / (d2 - d6)) * ac;
  } else if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0 && (d4 - d3) + (d5 - d6) > 0) {
    reg = 2;
    q = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  } else if (va + vb + vc > 0) {
    const double inv = 1.0 / (va + vb + vc);
    q = a + (vb * inv) * ab + (vc * inv) * ac;
  } else {
    // Degenerate (zero-area) triangle that slipped through every region test: fall back to
    // the closest of its three edges, each clamped segment projection.
    auto on_segment = [&p](const Vec3& s, const Vec3& e) {
      const Vec3 d = e - s;
      const double len2 = d.squaredNorm();
      const double t = len2 > 0 ? std::clamp((p - s).dot(d) / len2, 0.0, 1.0) : 0.0;
      return Vec3(s + t * d);
    };
    const Vec3 q1 = on_segment(a, b), q2 = on_segment(b, c), q3 = on_segment(c, a);
    const double e1 = (p - q1).squaredNorm(), e2 = (p - q2).squaredNorm(), e3 = (p - q3).squaredNorm();
    if (e1 <= e2 && e1 <= e3) {
      reg = 1;
      q = q1;
    } else if (e2 <= e3) {
      reg = 2;
      q = q2;
    } else {
      reg = 3;
      q = q3;
    }
  }
  if (region) *region = reg;
  return q;
}

// ---------------------------------------------------------------------------------------
// Plane
Result<Plane> Plane::make(const Vec3& point, const Vec3& normal) {
  if (auto s = finite_point(point, "point"); !s.ok()) return s.error();
  auto n = unit_direction(normal, "normal");
  if (!n.ok()) return n.error();
  Plane pl;
  pl.point_ = point;
  pl.normal_ = *n;
  return pl;
}

Aabb Plane::bounds() const {
  // Only a plane perpendicular to a coordinate axis has a finite extent (zero) along it.
  Aabb box;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(std::abs(normal_[i]) - 1.0) == 0.0) {
      box.lo[i] = point_[i];
      box.hi[i] = point_[i];
    }
  }
  return box;
}

bool Plane::is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const {
  // Any rotation about a line parallel to the normal maps the (infinite) plane onto itself.
  return is_finite(axis_point) && parallel(normal_, axis_dir);
}

// ---------------------------------------------------------------------------------------
// Disk
Result<Disk> Disk::make(const Vec3& center, const Vec3& normal, double radius, double inner_radius) {
  if (auto s = finite_point(center, "center"); !s.ok()) return s.error();
  auto n = unit_direction(normal, "normal");
  if (!n.ok()) return n.error();
  if (!(radius > 0) || !std::isfinite(radius)) {
    return invalid_argument("radius", "must be a finite positive length in metres");
  }
  if (!(inner_radius >= 0) || !(inner_radius < radius)) {
    return invalid_argument("inner_radius", "must be at least 0 and less than radius (metres)");
  }
  Disk d;
  d.center_ = center;
  d.normal_ = *n;
  d.radius_ = radius;
  d.inner_radius_ = inner_radius;
  return d;
}

int Disk::query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
  // Split p - center into the part along the normal (height h) and the in-plane part w.
  // Inside the annulus the closest point is the projection; otherwise it is the projection
  // pushed radially onto the nearer rim circle (the distance h^2 + (rho - R)^2 only grows
  // with |rho - R|).
  const Vec3 v = p - center_;
  const double h = v.dot(normal_);
  if (!(std::abs(h) < max_distance)) return 0;
  const Vec3 w = v - h * normal_;
  const double rho = w.norm();
  if (!(rho - radius_ < max_distance)) return 0;
  Vec3 q;
  if (rho > radius_) {
    q = center_ + (radius_ / rho) * w;
  } else if (rho < inner_radius_) {
    const Vec3 u = rho > 0 ? Vec3(w / rho) : any_perpendicular(normal_);
    q = center_ + inner_radius_ * u;
  } else {
    q = center_ + w;
  }
  const Vec3 diff = p - q;
  const double dist = diff.norm();
  if (!(dist < max_distance)) return 0;
  out[0].point = q;
  out[0].normal = dist > 0 ? Vec3(diff / dist) : (h >= 0 ? normal_ : Vec3(-normal_));
  out[0].distance = dist;
  out[0].element = 0;
  return 1;
}

Aabb Disk::bounds() const {
  Aabb box = empty_box();
  grow_by_circle(box, center_, normal_, radius_);
  return box;
}

bool Disk::is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const {
  return same_axis(center_, normal_, axis_point, axis_dir, radius_);
}

// ---------------------------------------------------------------------------------------
// Cylinders
namespace {
struct CylinderCheck {
  Vec3 dir;
};
Result<CylinderCheck> check_cylinder(const Vec3& axis_point, const Vec3& axis_dir, double radius,
                                     double s0, double s1) {
  if (auto s = finite_point(axis_point, "axis_point"); !s.ok()) return s.error();
  auto e = unit_direction(axis_dir, "axis_dir");
  if (!e.ok()) return e.error();
  if (!(radius > 0) || !std::isfinite(radius)) {
    return invalid_argument("radius", "must be a finite positive length in metres");
  }
  if (!std::isfinite(s0)) return invalid_argument("s0", "must be a finite axial position in metres");
  if (!std::isfinite(s1) || !(s1 > s0)) {
    return invalid_argument("s1", "must be a finite axial position greater than s0 (metres)");
  }
  return CylinderCheck{*e};
}

Aabb cylinder_box(const Vec3& a, const Vec3& e, double r, double s0, double s1) {
  Aabb box = empty_box();
  grow_by_circle(box, a + s0 * e, e, r);
  grow_by_circle(box, a + s1 * e, e, r);
  return box;
}
}  // namespace

template <CylinderSide kSide>
Result<Cylinder<kSide>> Cylinder<kSide>::make(const Vec3& axis_point, const Vec3& axis_dir, double radius,
                                              double s0, double s1) {
  auto chk = check_cylinder(axis_point, axis_dir, radius, s0, s1);
  if (!chk.ok()) return chk.error();
  Cylinder c;
  c.axis_point_ = axis_point;
  c.axis_dir_ = chk->dir;
  c.radius_ = radius;
  c.s0_ = s0;
  c.s1_ = s1;
  return c;
}

template <CylinderSide kSide>
int Cylinder<kSide>::query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
  const Vec3 v = p - axis_point_;
  const double s = v.dot(axis_dir_);
  if (s < s0_ || s > s1_) return 0;  // open ends: nothing beyond the axial range
  const Vec3 w = v - s * axis_dir_;
  const double rho = w.norm();
  constexpr bool kInside = kSide == CylinderSide::kInside;
  const double d = kInside ? radius_ - rho : rho - radius_;
  if (!(d < max_distance)) return 0;
  const Vec3 u = rho > 0 ? Vec3(w / rho) : any_perpendicular(axis_dir_);
  out[0].point = axis_point_ + s * axis_dir_ + radius_ * u;
  out[0].normal = kInside ? Vec3(-u) : u;  // towards the side where the particles are
  out[0].distance = d;
  out[0].element = 0;
  return 1;
}

template <CylinderSide kSide>
Aabb Cylinder<kSide>::bounds() const {
  return cylinder_box(axis_point_, axis_dir_, radius_, s0_, s1_);
}

template <CylinderSide kSide>
bool Cylinder<kSide>::is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const {
  return same_axis(axis_point_, axis_dir_, axis_point, axis_dir, radius_);
}

template class Cylinder<CylinderSide::kInside>;
template class Cylinder<CylinderSide::kOutside>;

// ---------------------------------------------------------------------------------------
// Cone
Result<Cone> Cone::make(const Vec3& axis_point, const Vec3& axis_dir, double s0, double radius0,
                        double s1, double radius1) {
  if (auto s = finite_point(axis_point, "axis_point"); !s.ok()) return s.error();
  auto e = unit_direction(axis_dir, "axis_dir");
  if (!e.ok()) return e.error();
  if (!std::isfinite(s0)) return invalid_argument("s0", "must be a finite axial position in metres");
  if (!std::isfinite(s1) || !(s1 > s0)) {
    return invalid_argument("s1", "must be a finite axial position greater than s0 (metres)");
  }
  if (!(radius0 >= 0) || !std::isfinite(radius0)) {
    return invalid_argument("radius0", "must be a finite length >= 0 in metres");
  }
  if (!(radius1 >= 0) || !std::isfinite(radius1)) {
    return invalid_argument("radius1", "must be a finite length >= 0 in metres");
  }
  if (radius0 == 0 && radius1 == 0) {
    return invalid_argument("radius1", "radius0 and radius1 must not both be 0 (the cone would be a line)");
  }
  Cone c;
  c.axis_point_ = axis_point;
  c.axis_dir_ = *e;
  c.s0_ = s0;
  c.r0_ = radius0;
  c.s1_ = s1;
  c.r1_ = radius1;
  c.r_max_ = std::max(radius0, radius1);
  return c;
}

int Cone::query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
  // Surface of revolution: a surface point at axial position s', radius rho' and angle a'
  // is at squared distance (s - s')^2 + rho^2 + rho'^2 - 2 rho rho' cos(a - a') from p
  // (s, rho, a). Because rho, rho' >= 0 this is smallest at a' = a, i.e. in p's own
  // meridian half-plane, where it equals (s - s')^2 + (rho - rho')^2. The closest point is
  // therefore the closest point of the 2-D generating segment (s0, r0)-(s1, r1) to
  // (s, rho), a clamped projection, mapped back to 3-D along p's radial direction.
  const Vec3 v = p - axis_point_;
  const double s = v.dot(axis_dir_);
  if (!(s > s0_ - max_distance && s < s1_ + max_distance)) return 0;  // bounding cylinder
  const Vec3 w = v - s * axis_dir_;
  const double rho = w.norm();
  if (!(rho < r_max_ + max_distance)) return 0;
  const double ds = s1_ - s0_;
  const double dr = r1_ - r0_;
  const double len2 = ds * ds + dr * dr;  // > 0 because s1 > s0
  const double t = std::clamp(((s - s0_) * ds + (rho - r0_) * dr) / len2, 0.0, 1.0);
  const double sq = s0_ + t * ds;
  const double rq = r0_ + t * dr;
  const double dist2 = (s - sq) * (s - sq) + (rho - rq) * (rho - rq);
  if (!(dist2 < max_distance * max_distance) || max_distance <= 0) return 0;
  const Vec3 u = rho > 0 ? Vec3(w / rho) : any_perpendicular(axis_dir_);
  const Vec3 q = axis_point_ + sq * axis_dir_ + rq * u;
  const Vec3 diff = p - q;
  const double dist = diff.norm();
  out[0].point = q;
  if (dist > 0) {
    out[0].normal = diff / dist;
  } else {
    // On the shell: the meridian normal (-dr, ds) of the generating segment.
    out[0].normal = ((-dr) * axis_dir_ + ds * u).normalized();
  }
  out[0].distance = dist;
  out[0].element = 0;
  return 1;
}

Aabb Cone::bounds() const {
  Aabb box = empty_box();
  grow_by_circle(box, axis_point_ + s0_ * axis_dir_, axis_dir_, r0_);
  grow_by_circle(box, axis_point_ + s1_ * axis_dir_, axis_dir_, r1_);
  return box;
}

bool Cone::is_axisymmetric_about(const Vec3& axis_point, const Vec3& axis_dir) const {
  return same_axis(axis_point_, axis_dir_, axis_point, axis_dir, r_max_);
}

// ---------------------------------------------------------------------------------------
// BoxHopper
Result<BoxHopper> BoxHopper::make(const Vec3& center_bottom, double lx0, double ly0, double lx1,
                                  double ly1, double height) {
  if (auto s = finite_point(center_bottom, "center_bottom"); !s.ok()) return s.error();
  const struct {
    double v;
    const char* name;
  } sizes[] = {{lx0, "lx0"}, {ly0, "ly0"}, {lx1, "lx1"}, {ly1, "ly1"}, {height, "height"}};
  for (const auto& sz : sizes) {
    if (!(sz.v > 0) || !std::isfinite(sz.v)) {
      return invalid_argument(sz.name, "must be a finite positive length in metres");
    }
  }
  BoxHopper h;
  const double a0 = 0.5 * lx0, b0 = 0.5 * ly0, a1 = 0.5 * lx1, b1 = 0.5 * ly1;
  const Vec3& c = center_bottom;
  auto bot = [&](double x, double y) { return Vec3(c + Vec3(x, y, 0)); };
  auto top = [&](double x, double y) { return Vec3(c + Vec3(x, y, height)); };
  // Each side is planar: e.g. the +x side is x = a0 + (a1 - a0) z / height, linear in z and
  // independent of y, so its four corners lie in one plane with normal
  // (1, 0, -(a1 - a0) / height) (normalised; outward = away from the axis).
  h.corners_[0][0] = bot(a0, -b0); h.corners_[0][1] = bot(a0, b0);
  h.corners_[0][2] = top(a1, b1);  h.corners_[0][3] = top(a1, -b1);
  h.corners_[1][0] = bot(-a0, b0); h.corners_[1][1] = bot(-a0, -b0);
  h.corners_[1][2] = top(-a1, -b1); h.corners_[1][3] = top(-a1, b1);
  h.corners_[2][0] = bot(a0, b0);  h.corners_[2][1] = bot(-a0, b0);
  h.corners_[2][2] = top(-a1, b1); h.corners_[2][3] = top(a1, b1);
  h.corners_[3][0] = bot(-a0, -b0); h.corners_[3][1] = bot(a0, -b0);
  h.corners_[3][2] = top(a1, -b1); h.corners_[3][3] = top(-a1, -b1);
  h.face_normal_[0] = Vec3(1, 0, -(a1 - a0) / height).normalized();
  h.face_normal_[1] = Vec3(-1, 0, -(a1 - a0) / height).normalized();
  h.face_normal_[2] = Vec3(0, 1, -(b1 - b0) / height).normalized();
  h.face_normal_[3] = Vec3(0, -1, -(b1 - b0) / height).normalized();
  for (int f = 0; f < kFaceCount; ++f) h.face_offset_[f] = h.face_normal_[f].dot(h.corners_[f][0]);
  h.box_.lo = c + Vec3(-std::max(a0, a1), -std::max(b0, b1), 0);
  h.box_.hi = c + Vec3(std::max(a0, a1), std::max(b0, b1), height);
  return h;
}

namespace {
// Relative tolerance (of the shape size) under which two closest points are the same point.
constexpr double kCoincideRelative = 1e-9;
}  // namespace

int BoxHopper::query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
  if (!(max_distance > 0)) return 0;  // two-sided: distances are >= 0
  for (int i = 0; i < 3; ++i) {
    if (p[i] <= box_.lo[i] - max_distance || p[i] >= box_.hi[i] + max_distance) return 0;
  }
  struct Candidate {
    Vec3 q;
    double dist;
  };
  Candidate cand[kFaceCount];
  bool found[kFaceCount] = {false, false, false, false};
  for (int f = 0; f < kFaceCount; ++f) {
    const double plane_d = face_normal_[f].dot(p) - face_offset_[f];
    if (!(std::abs(plane_d) < max_distance)) continue;  // the face is at least this far
    // The trapezoid is convex: its closest point is the nearer of its two triangles'.
    const Vec3* k = corners_[f];
    const Vec3 q1 = closest_point_on_triangle(p, k[0], k[1], k[2]);
    const Vec3 q2 = closest_point_on_triangle(p, k[0], k[2], k[3]);
    const double e1 = (p - q1).squaredNorm(), e2 = (p - q2).squaredNorm();
    const Vec3 q = e1 <= e2 ? q1 : q2;
    const double dist = std::sqrt(std::min(e1, e2));
    if (!(dist < max_distance)) continue;
    cand[f] = {q, dist};
    found[f] = true;
  }
  // Neighbouring faces share a corner edge. Near its convex side both faces report a point
  // of that edge; the contact must be counted once:
  //  * same point (p in the edge's own region): keep the lower face index;
  //  * face X's point lies on face Y (its edge) while Y's own point is closer: X's point is
  //    not a local minimum of the distance to the surface, so drop X.
  // Inside the funnel (the concave side) both faces give distinct interior points: both stay.
  const double tol = kCoincideRelative * (box_.hi - box_.lo).norm();
  int n = 0;
  for (int f = 0; f < kFaceCount; ++f) {
    if (!found[f]) continue;
    bool keep = true;
    for (int g = 0; g < kFaceCount && keep; ++g) {
      if (g == f || !found[g]) continue;
      if ((cand[f].q - cand[g].q).norm() <= tol) {
        if (g < f) keep = false;
      } else if (cand[g].dist < cand[f].dist || (cand[g].dist == cand[f].dist && g < f)) {
        const Vec3* k = corners_[g];
        const Vec3 a = closest_point_on_triangle(cand[f].q, k[0], k[1], k[2]);
        const Vec3 b = closest_point_on_triangle(cand[f].q, k[0], k[2], k[3]);
        const double off = std::min((a - cand[f].q).norm(), (b - cand[f].q).norm());
        if (off <= tol) keep = false;
      }
    }
    if (!keep) continue;
    const Vec3 diff = p - cand[f].q;
    out[n].point = cand[f].q;
    out[n].normal = cand[f].dist > 0 ? Vec3(diff / cand[f].dist) : face_normal_[f];
    out[n].distance = cand[f].dist;
    out[n].element = f;
    ++n;
  }
  return n;
}

Aabb BoxHopper::bounds() const { return box_; }

bool BoxHopper::is_axisymmetric_about(const Vec3&, const Vec3&) const {
  // Rectangular cross-sections: at most a 90/180 degree symmetry, never a continuous one.
  return false;
}

// ---------------------------------------------------------------------------------------
// ScrewFlight
//
// Geometry. With phi = atan2(z, y) and c = handedness * pitch / (2 pi), the face at axial
// offset dx from the mid-surface is the helicoid
//     S(r, phi) = (c (phi - phase) + dx, r cos phi, r sin phi),  r in [r_s, r_o], phi real;
// letting phi run over all reals covers every turn (phi + 2 pi is one pitch further on).
// For p = (px, rho cos theta, rho sin theta) write phi = theta + psi and
// u = px - c (theta - phase) - dx. Then
//     |p - S|^2 = (u - c psi)^2 + rho^2 + r^2 - 2 r rho cos psi
//               = (u - c psi)^2 + (r - rho cos psi)^2 + rho^2 sin^2 psi.
// For fixed psi the best r is the projection rho cos psi clamped to [r_s, r_o] (call it
// r*); clamping at r_o means the closest feature is the rim edge helix. That leaves the
// 1-D function
//     g(psi) = (u - c psi)^2 + (rho cos psi - r*)^2 + rho^2 sin^2 psi,
// which is C1 (the clamp is an envelope), with
//     g'(psi)/2 = c (c psi - u) + rho r* sin psi,
//     g''(psi)/2 = c^2 + rho (r*' sin psi + r* cos psi), r*' = -rho sin psi when unclamped.
// Every local minimum of g is the closest point of one sheet (one turn) of the face. Since
// g >= (u - c psi)^2, a minimum below L^2 has |u - c psi| < L: only a window of width 2L/|c|
// in psi can matter. The window is sampled at kFlightSampleStep to bracket each minimum,
// and each bracket is refined with Newton's method safeguarded by bisection (a bracket
// where g' does not change sign has its minimum at an end).
// u is first reduced modulo the pitch (shifting psi by whole turns), so psi stays small.
//
// The rim band r = r_o, |offset| <= t/2 is a piece of a cylinder: its closest point is the
// radial projection when that lies inside the band; otherwise the closest band point is on
// an edge helix, which the clamped face search already finds.
namespace {
constexpr double kFlightSampleStep = 0.2;  // rad; minima of g are ~2 pi apart (one per turn)
constexpr int kFlightMaxSamples = 96;      // caps the sampling loop per face
constexpr int kFlightMaxNewton = 40;       // caps the Newton/bisection refinement
constexpr double kFlightPsiTolerance = 1e-13;
}  // namespace

Result<ScrewFlight> ScrewFlight::make(double x0, double x1, double shaft_radius, double outer_radius,
                                      double pitch, double thickness, int handedness, double phase) {
  if (!std::isfinite(x0)) return invalid_argument("x0", "must be a finite axial position in metres");
  if (!std::isfinite(x1) || !(x1 > x0)) {
    return invalid_argument("x1", "must be a finite axial position greater than x0 (metres)");
  }
  if (!(shaft_radius >= 0) || !std::isfinite(shaft_radius)) {
    return invalid_argument("shaft_radius", "must be a finite length >= 0 in metres");
  }
  if (!std::isfinite(outer_radius) || !(outer_radius > shaft_radius)) {
    return invalid_argument("outer_radius", "must be a finite length greater than shaft_radius (metres)");
  }
  if (!(pitch > 0) || !std::isfinite(pitch)) {
    return invalid_argument("pitch", "must be a finite positive length in metres");
  }
  if (!(thickness > 0) || !(thickness < pitch)) {
    return invalid_argument("thickness", "must be greater than 0 and less than pitch (metres)");
  }
  if (handedness != 1 && handedness != -1) {
    return invalid_argument("handedness", "must be +1 (right-handed) or -1 (left-handed)");
  }
  if (!std::isfinite(phase)) return invalid_argument("phase", "must be a finite angle in radians");
  ScrewFlight s;
  s.x0_ = x0;
  s.x1_ = x1;
  s.r_s_ = shaft_radius;
  s.r_o_ = outer_radius;
  s.pitch_ = pitch;
  s.t_ = thickness;
  s.hand_ = handedness;
  s.phase_ = phase;
  s.c_ = handedness * pitch / (2 * kPi);
  return s;
}

double ScrewFlight::axial_offset(const Vec3& p) const {
  const double theta = std::atan2(p.z(), p.y());
  double d = p.x() - c_ * (theta - phase_);
  d -= pitch_ * std::floor(d / pitch_ + 0.5);
  return d;
}

bool ScrewFlight::contains(const Vec3& p) const {
  if (p.x() < x0_ || p.x() > x1_) return false;
  const double rho = std::hypot(p.y(), p.z());
  if (rho < r_s_ || rho > r_o_) return false;
  return std::abs(axial_offset(p)) <= 0.5 * t_;
}

int ScrewFlight::face_minima(const Vec3& p, double rho, double theta, double face_dx, double window,
                             double limit2, FaceHit hits[], int max_hits) const {
  double u = p.x() - c_ * (theta - phase_) - face_dx;
  u -= pitch_ * std::floor(u / pitch_ + 0.5);  // whole turns: same surface, smaller psi
  const double c = c_;
  const double rs = r_s_, ro = r_o_;
  auto rstar = [&](double psi) { return std::clamp(rho * std::cos(psi), rs, ro); };
  auto g = [&](double psi) {
    const double ax = u - c * psi;
    const double rp = rho * std::cos(psi);
    const double r = std::clamp(rp, rs, ro);
    const double sn = rho * std::sin(psi);
    return ax * ax + (rp - r) * (rp - r) + sn * sn;
  };
  auto half_dg = [&](double psi) { return c * (c * psi - u) + rho * rstar(psi) * std::sin(psi); };
  auto half_d2g = [&](double psi) {
    const double cs = std::cos(psi), sn = std::sin(psi);
    const double rp = rho * cs;
    if (rp > rs && rp < ro) return c * c + rho * rho * (cs * cs - sn * sn);
    return c * c + rho * std::clamp(rp, rs, ro) * cs;
  };

  // Window where |u - c psi| <= window.
  double lo = (u - window) / c, hi = (u + window) / c;
  if (lo > hi) std::swap(lo, hi);
  const int intervals = std::clamp(static_cast<int>(std::ceil((hi - lo) / kFlightSampleStep)), 2,
                                   kFlightMaxSamples - 1);
  const double step = (hi - lo) / intervals;
  // Samples of g on the uniform grid; cos/sin advance by a rotation (angle addition), so
  // the grid costs one sincos pair instead of one per sample.
  double gs[kFlightMaxSamples];
  {
    const double cstep = std::cos(step), sstep = std::sin(step);
    double cs = std::cos(lo), sn = std::sin(lo);
    for (int i = 0; i <= intervals; ++i) {
      const double psi = lo + i * step;
      const double ax = u - c * psi;
      const double rp = rho * cs;
      const double r = std::clamp(rp, rs, ro);
      const double rsn = rho * sn;
      gs[i] = ax * ax + (rp - r) * (rp - r) + rsn * rsn;
      const double next_cs = cs * cstep - sn * sstep;
      sn = sn * cstep + cs * sstep;
      cs = next_cs;
    }
  }

  int n = 0;
  for (int i = 0; i <= intervals && n < max_hits; ++i) {
    const bool left_ok = i == 0 || gs[i] < gs[i - 1];
    const bool right_ok = i == intervals || gs[i] <= gs[i + 1];
    if (!left_ok || !right_ok) continue;
    double a = lo + std::max(i - 1, 0) * step;
    double b = lo + std::min(i + 1, intervals) * step;
    double psi = lo + i * step;
    const double ha = half_dg(a), hb = half_dg(b);
    if (ha < 0 && hb > 0) {
      // Safeguarded Newton on g'(psi) = 0 inside [a, b], where g' changes sign.
      for (int it = 0; it < kFlightMaxNewton; ++it) {
        const double hv = half_dg(psi);
        if (hv < 0) a = psi; else b = psi;
        const double d2 = half_d2g(psi);
        double next = d2 > 0 ? psi - hv / d2 : 0.5 * (a + b);
        if (!(next > a && next < b)) next = 0.5 * (a + b);
        const bool done = std::abs(next - psi) <= kFlightPsiTolerance * (1 + std::abs(psi));
        psi = next;
        if (done || b - a <= kFlightPsiTolerance * (1 + std::abs(psi))) break;
      }
    } else {
      // g' does not change sign from a to b: g is monotone across the bracket (or has a
      // maximum inside), so its smallest value there is at an end. At the window's ends
      // g >= window^2, so these candidates are normally rejected just below.
      psi = g(a) <= g(b) ? a : b;
    }
    const double d2 = g(psi);
    if (!(d2 < limit2)) continue;
    const double r = rstar(psi);
    const double phi = theta + psi;
    const double xq = p.x() - (u - c * psi);
    if (xq < x0_ || xq > x1_) continue;  // that part of the sheet is beyond the flight's end
    const Vec3 q(xq, r * std::cos(phi), r * std::sin(phi));
    bool duplicate = false;
    for (int k = 0; k < n; ++k) {
      if ((hits[k].point - q).norm() <= 1e-9 * r_o_) duplicate = true;
    }
    if (duplicate) continue;
    hits[n++] = FaceHit{d2, q, r >= ro};
  }
  return n;
}

// Fast path (query). Three steps, each exact, so the results are those of the robust search:
//
// 1. Lower bound on the distance to a face, no trigonometry beyond theta. Let
//    delta(q) = x - c (phi - phase) (mod pitch) be the axial offset of q from the mid-surface
//    at q's own angle; every point of the face at offset dx has delta = dx, every point of
//    the rim band |delta| <= t/2. Along a unit-speed path at radius r,
//        |d delta / ds| = |x' - c phi'| = |x' * 1 + (r phi') * (-c / r)|
//                      <= sqrt(x'^2 + r^2 phi'^2) sqrt(1 + c^2 / r^2) <= sqrt(1 + c^2 / r^2)
//    (Cauchy-Schwarz). On the straight segment from p to a surface point q at distance D the
//    radius is >= rho - D (the distance to the axis is 1-Lipschitz), so if D < L and
//    rho > L the segment stays at r > s = rho - L > 0 (delta stays continuous: it never
//    crosses the axis) and delta changes by at most D sqrt(1 + c^2 / s^2). It must change by
//    at least gap = |u|, the offset from p to the face's nearest sheet reduced modulo the
//    pitch. Hence D >= |u| s / sqrt(s^2 + c^2): if that is >= L, no point of this face lies
//    within L. (This is the tilted-plane estimate |u| rho / sqrt(rho^2 + c^2) with rho made
//    smaller by L, which only lowers it since s / sqrt(s^2 + c^2) grows with s.)
//
// 2. Where the face can be within L = window, the minimum is unique and lies in a small
//    psi-interval W. In g(psi) (see above), g >= (u - c psi)^2 and g >= rho^2 sin^2 psi,
//    so g < L^2 needs |u - c psi| < L (the axial window [A, B]) and rho |sin psi| < L, i.e.
//    psi within asin(L / rho) of a multiple of pi. Require L <= rho / 2: then
//    asin(L / rho) <= a := (pi / 2) (L / rho) <= pi / 4 (sin x >= 2x / pi on [0, pi/2]), the
//    branches about +-pi, +-2pi, ... lie beyond |psi| > 3 pi / 4, and if also
//    |A|, |B| <= 3 pi / 4 every psi with g < L^2 lies in W = [A, B] n [-a, a].
//    On |psi| <= pi / 4, g is strictly convex: g'/2 = h(psi) = c^2 psi - c u + rho k(psi)
//    with k = r* sin psi; k = rho sin(2 psi) / 2 where r* is unclamped and r_bound sin psi
//    where it is clamped, each piece non-decreasing on [-pi/4, pi/4], and k is continuous,
//    so k is non-decreasing and h strictly increasing (c != 0). So g has at most one local
//    minimum in W; if it sits at an end of W, g >= L^2 there (each end has |u - c psi| = L
//    or rho |sin psi| >= L) and there is no contact -- the robust search rejects such ends
//    the same way.
//    A second bound prunes before iterating: sin is concave on [0, pi], so for |psi| <= a,
//    |sin psi| >= |psi| sin(a) / a >= |psi| (1 - a^2 / 6) =: kappa |psi|, and on W
//        g >= (u - c psi)^2 + (kappa rho psi)^2 >= u^2 m^2 / (c^2 + m^2),  m = kappa rho,
//    the minimum of that quadratic over all psi; if it is >= L^2 there is no contact.
//
// 3. Newton on h = 0 inside W, started from the root of the linearised h (sin psi ~ psi,
//    r* ~ clamp(rho)) plus its cubic correction, safeguarded by the bracket (h(0) = -c u
//    gives one end for free; an end whose sign is unknown is evaluated only when a step
//    would cross it). Small steps update (cos psi, sin psi) by a rotation with Taylor
//    series for the step's sine and cosine (error below 1e-26), so a converged query
//    costs one sincos. Iterations are capped; an uncertified answer falls back to the
//    robust search.
namespace {
constexpr int kFlightFastMaxNewton = 12;     // caps the fast Newton iteration
constexpr double kFlightRotateStep = 1e-4;   // rad; smaller steps rotate (cos, sin) by Taylor
constexpr double kFlightBoundSlack = 1e-9;   // relative slack on the rejection bounds
}  // namespace

int ScrewFlight::face_minimum_fast(const Vec3& p, double rho, double u, double window, double limit2,
                                   FaceHit* hit) const {
  const double c = c_;
  const double ac = std::abs(c);
  const double au = std::abs(u);
  // Step 1 (valid for any u): the Lipschitz bound, squared: u^2 s^2 >= L^2 (s^2 + c^2).
  const double s = rho - window;
  if (u * u * s * s >= limit2 * (s * s + c * c) * (1 + kFlightBoundSlack)) return 0;
  // Step 2: one convex piece; otherwise let the robust search decide.
  constexpr double kThreeQuarterPi = 0.75 * kPi;
  if (!(au + window <= kThreeQuarterPi * ac)) return -1;
  const double a = 0.5 * kPi * window / rho;  // <= pi / 4 (window <= rho / 2 checked by the caller)
  const double m = rho * (1 - a * a / 6);
  if (u * u * m * m >= limit2 * (c * c + m * m) * (1 + kFlightBoundSlack)) return 0;
  double lo = (u - window) / c, hi = (u + window) / c;
  if (lo > hi) std::swap(lo, hi);
  lo = std::max(lo, -a);
  hi = std::min(hi, a);
  if (!(lo < hi)) return 0;

  const double rs = r_s_, ro = r_o_;
  // h = g'/2 and h' = g''/2 from (cos psi, sin psi); h' is the one-sided second derivative
  // at a clamp boundary (h is only piecewise smooth there; the bracket keeps Newton safe).
  auto eval = [&](double psi, double cs, double sn, double& hp) {
    const double rp = rho * cs;
    if (rp > rs && rp < ro) {
      hp = c * c + rho * rho * (cs * cs - sn * sn);
      return c * (c * psi - u) + rho * rp * sn;
    }
    const double r = rp <= rs ? rs : ro;
    hp = c * c + rho * r * cs;
    return c * (c * psi - u) + rho * r * sn;
  };
  // Bracket: h(lo) < 0 < h(hi) is assumed until a step would cross an end whose sign has
  // not been checked; h(0) = -c u settles one side when 0 is inside.
  bool lo_known = false, hi_known = false;
  if (lo < 0 && 0 < hi) {
    if (c * u > 0) {
      lo = 0;
      lo_known = true;
    } else if (c * u < 0) {
      hi = 0;
      hi_known = true;
    }
  }
  const double r0 = std::clamp(rho, rs, ro);
  double psi = c * u / (c * c + rho * r0);
  if (rho > rs && rho < ro) {
    // Unclamped: h = (c^2 + rho^2) psi - c u - (2/3) rho^2 psi^3 + O(psi^5).
    psi += (2.0 / 3.0) * rho * rho * psi * psi * psi / (c * c + rho * rho);
  }
  if (!(psi > lo && psi < hi)) psi = 0.5 * (lo + hi);
  double cs = std::cos(psi), sn = std::sin(psi);
  bool converged = false;
  for (int it = 0; it < kFlightFastMaxNewton; ++it) {
    double hp;
    const double hv = eval(psi, cs, sn, hp);
    if (hv < 0) {
      lo = psi;
      lo_known = true;
    } else {
      hi = psi;
      hi_known = true;
    }
    double next = hp > 0 ? psi - hv / hp : 0.5 * (lo + hi);
    // A step this small ends the iteration wherever it lands (h(psi) = 0 exactly gives
    // next == psi, which is also the new end of the bracket).
    const bool tiny = std::abs(next - psi) <= kFlightPsiTolerance * (1 + std::abs(psi));
    if (!tiny && !(next > lo && next < hi)) {
      // The step leaves the bracket. An end not yet checked may show that h has no root in
      // W: then g's minimum over W is at that end, where g >= L^2 -- no contact.
      const bool up = !(next <= lo);
      if (up && !hi_known) {
        double hp_end;
        if (eval(hi, std::cos(hi), std::sin(hi), hp_end) <= 0) return 0;
        hi_known = true;
      } else if (!up && !lo_known) {
        double hp_end;
        if (eval(lo, std::cos(lo), std::sin(lo), hp_end) >= 0) return 0;
        lo_known = true;
      }
      next = 0.5 * (lo + hi);
    }
    const double step = next - psi;
    const bool done = tiny || hi - lo <= kFlightPsiTolerance * (1 + std::abs(psi));
    if (std::abs(step) <= kFlightRotateStep) {
      const double d2 = step * step;
      const double sd = step * (1 - d2 / 6 * (1 - d2 / 20));
      const double cd = 1 - d2 / 2 * (1 - d2 / 12);
      const double next_cs = cs * cd - sn * sd;
      sn = sn * cd + cs * sd;
      cs = next_cs;
    } else {
      cs = std::cos(next);
      sn = std::sin(next);
    }
    psi = next;
    if (done) {
      converged = true;
      break;
    }
  }
  if (!converged) return -1;
  // Converged onto an end of W whose sign was never checked: h has no root inside W, the
  // minimum over W is that end, and g >= L^2 there.
  const double end_tol = 2 * kFlightPsiTolerance * (1 + std::abs(psi));
  if ((!lo_known && psi - lo <= end_tol) || (!hi_known && hi - psi <= end_tol)) return 0;
  const double rp = rho * cs;
  const double r = std::clamp(rp, rs, ro);
  const double ax = u - c * psi;
  const double rsn = rho * sn;
  const double d2 = ax * ax + (rp - r) * (rp - r) + rsn * rsn;
  if (!(d2 < limit2)) return 0;
  const double xq = p.x() - ax;
  if (xq < x0_ || xq > x1_) return 0;  // that part of the sheet is beyond the flight's end
  // Direction of phi = theta + psi by angle addition.
  const double cos_t = p.y() / rho, sin_t = p.z() / rho;
  const double cphi = cos_t * cs - sin_t * sn, sphi = sin_t * cs + cos_t * sn;
  *hit = FaceHit{d2, Vec3(xq, r * cphi, r * sphi), r >= ro};
  return 1;
}

int ScrewFlight::query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
  // Cheap rejections: the flight ends at x0/x1, and every surface point has r in [r_s, r_o].
  if (p.x() < x0_ || p.x() > x1_) return 0;
  // sqrt rather than hypot (no overflow guard needed: a huge y or z gives rho = inf, which
  // the radial test rejects; it differs from hypot by at most an ulp).
  const double rho = std::sqrt(p.y() * p.y() + p.z() * p.z());
  if (!(rho < r_o_ + max_distance) || !(rho > r_s_ - max_distance)) return 0;
  const double theta = std::atan2(p.z(), p.y());
  double offset = p.x() - c_ * (theta - phase_);
  offset -= pitch_ * std::floor(offset / pitch_ + 0.5);
  const double half_t = 0.5 * t_;
  const double gap = std::abs(offset) - half_t;  // axial offset to the nearest face's sheet
  const bool inside = rho >= r_s_ && rho <= r_o_ && gap <= 0;
  if (!inside && !(max_distance > 0)) return 0;
  const double window = inside ? std::max(max_distance, half_t) : max_distance;
  const double limit2 = window * window;
  const bool fast = window <= 0.5 * rho;
  if (fast && gap > 0) {
    // Whole-point rejection by step 1's bound on the nearer face (the other face and every
    // other sheet are at least as far in offset; the rim band needs gap <= 0).
    const double s = rho - window;
    if (gap * gap * s * s >= limit2 * (s * s + c_ * c_) * (1 + kFlightBoundSlack)) return 0;
  }

  // Outside the fast path's assumptions the robust search decides, on exactly its own
  // inputs (rho by hypot: its sampling is not continuous in rho at degenerate minima).
  if (!fast) return query_reference(p, max_distance, out);

  FaceHit hits[2][kMaxHitsPerFace];
  int count[2];
  {
    const double half_p = 0.5 * pitch_;
    for (int f = 0; f < 2; ++f) {
      const double dx = f == 0 ? half_t : -half_t;
      double u = offset - dx;  // in [-pitch/2 - t/2, pitch/2 + t/2): one shift reduces it
      if (u < -half_p) u += pitch_;
      if (u >= half_p) u -= pitch_;
      count[f] = face_minimum_fast(p, rho, u, window, limit2, &hits[f][0]);
      if (count[f] < 0) {
        count[f] = face_minima(p, std::hypot(p.y(), p.z()), theta, dx, window, limit2, hits[f],
                               kMaxHitsPerFace);
      }
    }
  }
  if (count[0] == 0 && count[1] == 0 && !(rho >= r_s_ && gap <= 0)) return 0;
  return assemble(p, rho, offset, inside, max_distance, hits, count, out);
}

int ScrewFlight::query_reference(const Vec3& p, double max_distance,
                                 SurfacePoint out[kMaxSurfacePoints]) const {
  if (p.x() < x0_ || p.x() > x1_) return 0;
  const double rho = std::hypot(p.y(), p.z());
  if (!(rho < r_o_ + max_distance) || !(rho > r_s_ - max_distance)) return 0;
  const double theta = std::atan2(p.z(), p.y());
  const double offset = axial_offset(p);
  const double half_t = 0.5 * t_;
  const bool inside = rho >= r_s_ && rho <= r_o_ && std::abs(offset) <= half_t;
  if (!inside && !(max_distance > 0)) return 0;
  // Inside, the nearest face is at most t/2 away (straight along x), so that bounds the
  // search even when max_distance is small.
  const double window = inside ? std::max(max_distance, half_t) : max_distance;
  const double limit2 = window * window;

  FaceHit hits[2][kMaxHitsPerFace];
  int count[2];
  count[0] = face_minima(p, rho, theta, +half_t, window, limit2, hits[0], kMaxHitsPerFace);
  count[1] = face_minima(p, rho, theta, -half_t, window, limit2, hits[1], kMaxHitsPerFace);
  return assemble(p, rho, offset, inside, max_distance, hits, count, out);
}

int ScrewFlight::assemble(const Vec3& p, double rho, double offset, bool inside, double max_distance,
                          const FaceHit hits[2][kMaxHitsPerFace], const int count[2],
                          SurfacePoint out[kMaxSurfacePoints]) const {
  const double half_t = 0.5 * t_;
  // Rim band: radial projection, valid when p is axially within the flight at its own angle
  // and not inside the shaft (from there the rim is behind the solid).
  const bool rim_valid = rho > 0 && rho >= r_s_ && std::abs(offset) <= half_t;
  const double rim_dist = std::abs(rho - r_o_);
  Vec3 rim_q = Vec3::Zero(), radial = Vec3::Zero();
  if (rim_valid) {
    radial = Vec3(0, p.y() / rho, p.z() / rho);
    rim_q = Vec3(p.x(), r_o_ * radial.y(), r_o_ * radial.z());
  }

  // Used only when p lies exactly on the surface (no direction from p - q). The helicoid's
  // normal dS/dr x dS/dphi = (r, c sin phi, -c cos phi) points to +x for r > 0, i.e. out
  // of the solid through the +t/2 face; in Cartesian terms r sin phi = z, r cos phi = y.
  auto face_normal = [&](const Vec3& q, int element) {
    const double r = std::hypot(q.y(), q.z());
    const Vec3 nrm = r > 0 ? Vec3(r, c_ * q.z() / r, -c_ * q.y() / r).normalized() : Vec3(Vec3::UnitX());
    return element == 0 ? nrm : Vec3(-nrm);
  };

  if (inside) {
    // Report only the nearest boundary point, with negative distance: that is the way out.
    double best2 = 1e300;
    Vec3 best_q = Vec3::Zero();
    int best_e = -1;
    for (int f = 0; f < 2; ++f) {
      for (int k = 0; k < count[f]; ++k) {
        if (hits[f][k].dist2 < best2) {
          best2 = hits[f][k].dist2;
          best_q = hits[f][k].point;
          best_e = f;
        }
      }
    }
    if (rim_valid && rim_dist * rim_dist < best2) {
      best2 = rim_dist * rim_dist;
      best_q = rim_q;
      best_e = 2;
    }
    if (best_e < 0) return 0;  // only possible with p cut off by an end
    const double dist = std::sqrt(best2);
    out[0].point = best_q;
    if (dist > 0) {
      const double dn = (best_q - p).norm();
      out[0].normal = dn > 0 ? Vec3((best_q - p) / dn) : (best_e == 2 ? radial : face_normal(best_q, best_e));
    } else {
      out[0].normal = best_e == 2 ? radial : face_normal(best_q, best_e);
    }
    out[0].distance = -dist;
    out[0].element = best_e;
    return 1;
  }

  const bool rim_hit = rim_valid && rim_dist < max_distance;
  const double tol = 1e-9 * r_o_;
  int n = 0;
  for (int f = 0; f < 2; ++f) {
    for (int k = 0; k < count[f] && n < kMaxSurfacePoints; ++k) {
      const FaceHit& h = hits[f][k];
      const double dist = std::sqrt(h.dist2);
      if (!(dist < max_distance)) continue;
      // A face point on the rim edge helix also belongs to the rim band: if the band has a
      // closer point, this one is not a local minimum; if it is the same point, the face
      // (lower element) keeps it and the rim is dropped below.
      if (h.on_rim_edge && rim_hit && rim_dist <= dist && (h.point - rim_q).norm() > tol) continue;
      out[n].point = h.point;
      // Normalised from p - q itself: dividing by dist (from g) is unit only to about
      // 1e-17 m / dist, which matters for p very near the face.
      const Vec3 dp = p - h.point;
      const double dn = dp.norm();
      out[n].normal = dist > 0 && dn > 0 ? Vec3(dp / dn) : face_normal(h.point, f);
      out[n].distance = dist;
      out[n].element = f;
      ++n;
    }
  }
  if (rim_hit && n < kMaxSurfacePoints) {
    bool duplicate = false;
    for (int k = 0; k < n; ++k) {
      if ((out[k].point - rim_q).norm() <= tol) duplicate = true;
    }
    if (!duplicate) {
      out[n].point = rim_q;
      const double dn = (p - rim_q).norm();
      out[n].normal = rim_dist > 0 && dn > 0 ? Vec3((p - rim_q) / dn) : radial;
      out[n].distance = rim_dist;
      out[n].element = 2;
      ++n;
    }
  }
  return n;
}

Aabb ScrewFlight::bounds() const {
  Aabb box;
  box.lo = Vec3(x0_, -r_o_, -r_o_);
  box.hi = Vec3(x1_, r_o_, r_o_);
  return box;
}

bool ScrewFlight::is_axisymmetric_about(const Vec3&, const Vec3&) const {
  // A helix is invariant under a screw motion (rotation plus axial shift), never under a
  // rotation alone.
  return false;
}

}  // namespace dem::geom
