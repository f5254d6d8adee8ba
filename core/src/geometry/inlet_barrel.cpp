#include "dem/geometry/inlet_barrel.hpp"

#include <algorithm>
#include <cmath>

namespace dem::geom {

namespace {
// Element numbers (contact-history keys).
constexpr int kLateral = 0;
constexpr int kEdgePlus = 1;   // straight edge at phi = +half_angle
constexpr int kEdgeMinus = 2;  // straight edge at phi = -half_angle
constexpr int kArcStart = 3;   // arc edge at s = w0
constexpr int kArcEnd = 4;     // arc edge at s = w1
}  // namespace

Result<InletBarrel> InletBarrel::make(const Vec3& axis_point, const Vec3& axis_dir, double radius, double s0,
                                      double s1, const Vec3& up, double window_s0, double window_s1,
                                      double half_angle) {
  if (!axis_point.allFinite() || !axis_dir.allFinite() || axis_dir.norm() < 1e-12)
    return invalid_argument("inlet_barrel.axis", "axis must be a finite non-zero vector");
  if (!(std::isfinite(radius) && radius > 0)) return invalid_argument("inlet_barrel.radius", "radius must be > 0");
  if (!(std::isfinite(s0) && std::isfinite(s1) && s1 > s0))
    return invalid_argument("inlet_barrel.length", "needs s0 < s1, both finite");
  if (!(std::isfinite(window_s0) && std::isfinite(window_s1) && window_s1 > window_s0))
    return invalid_argument("inlet_barrel.window", "window needs w0 < w1, both finite");
  if (!(std::isfinite(half_angle) && half_angle > 0 && half_angle < kPi))
    return invalid_argument("inlet_barrel.half_angle", "window half-angle must lie in (0, pi)");
  InletBarrel b;
  b.axis_point_ = axis_point;
  b.axis_dir_ = axis_dir.normalized();
  Vec3 e1 = up - up.dot(b.axis_dir_) * b.axis_dir_;
  if (!e1.allFinite() || e1.norm() < 1e-9)
    return invalid_argument("inlet_barrel.up", "`up` must not be parallel to the axis");
  b.e1_ = e1.normalized();
  b.e2_ = b.axis_dir_.cross(b.e1_);
  b.radius_ = radius;
  b.s0_ = s0;
  b.s1_ = s1;
  b.w0_ = std::max(window_s0, s0);
  b.w1_ = std::min(window_s1, s1);
  b.half_angle_ = half_angle;
  b.cos_half_angle_ = std::cos(half_angle);
  return b;
}

int InletBarrel::query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const {
  const Vec3 v = p - axis_point_;
  const double s = v.dot(axis_dir_);
  if (s < s0_ || s > s1_) return 0;
  const double a = v.dot(e1_), b = v.dot(e2_);
  // sqrt, not hypot (no overflow at a feeder's scale); in_opening() needs no atan2.
  const double rho = std::sqrt(a * a + b * b);
  // Outside the barrel, within the opening's angle, axially past an arc edge of the window
  // by less than its height above the barrel (over the hopper's end wall, say): in the
  // rim's shadow. Its nearest surface is that edge, as it was just inside the window; the
  // wall below would put it deep "inside" the wall one step after it stood clear of it.
  int shadow_edge = -1;
  if (rho > radius_ && a >= rho * cos_half_angle_) {
    const double depth = rho - radius_;
    if (w0_ > s0_ && s < w0_ && w0_ - s < depth) shadow_edge = kArcStart;
    if (w1_ < s1_ && s > w1_ && s - w1_ < depth) shadow_edge = kArcEnd;
  }
  if (shadow_edge < 0 && !in_opening(s, a, rho)) {
    const double d = radius_ - rho;
    if (!(d < max_distance)) return 0;
    const Vec3 u = rho > 0 ? Vec3((a * e1_ + b * e2_) / rho) : e1_;
    out[0].point = axis_point_ + s * axis_dir_ + radius_ * u;
    out[0].normal = -u;
    out[0].distance = d;
    out[0].element = kLateral;
    return 1;
  }
  // In the opening or its shadow: the nearest point of the rim (see the header for the
  // candidates; in the shadow, only the edge casting it).
  double best = 1e300;
  Vec3 best_point = Vec3::Zero();
  int best_element = -1;
  auto consider = [&](const Vec3& q, int element) {
    const double d = (p - q).norm();
    if (d < best) {
      best = d;
      best_point = q;
      best_element = element;
    }
  };
  const Vec3 u = rho > 0 ? Vec3((a * e1_ + b * e2_) / rho) : e1_;
  if (shadow_edge >= 0) {
    consider(axis_point_ + (shadow_edge == kArcStart ? w0_ : w1_) * axis_dir_ + radius_ * u, shadow_edge);
  } else {
    const Vec3 on_axis = axis_point_ + s * axis_dir_;
    for (int sign : {+1, -1}) {
      const double ang = sign * half_angle_;
      consider(on_axis + radius_ * (std::cos(ang) * e1_ + std::sin(ang) * e2_), sign > 0 ? kEdgePlus : kEdgeMinus);
    }
    // An arc edge exists only where the barrel goes on beyond the window.
    if (w0_ > s0_) consider(axis_point_ + w0_ * axis_dir_ + radius_ * u, kArcStart);
    if (w1_ < s1_) consider(axis_point_ + w1_ * axis_dir_ + radius_ * u, kArcEnd);
  }
  if (!(best < max_distance) || best <= 0) return 0;
  out[0].point = best_point;
  out[0].normal = (p - best_point) / best;
  out[0].distance = best;
  out[0].element = best_element;
  return 1;
}

Aabb InletBarrel::bounds() const {
  // Box of the two end circles: per axis, the circle's half-extent is R * sqrt(1 - a_k^2).
  Aabb box;
  const Vec3 c0 = axis_point_ + s0_ * axis_dir_, c1 = axis_point_ + s1_ * axis_dir_;
  for (int k = 0; k < 3; ++k) {
    const double ext = radius_ * std::sqrt(std::max(0.0, 1.0 - axis_dir_[k] * axis_dir_[k]));
    box.lo[k] = std::min(c0[k], c1[k]) - ext;
    box.hi[k] = std::max(c0[k], c1[k]) + ext;
  }
  return box;
}

}  // namespace dem::geom
