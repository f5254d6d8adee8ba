// Triangles of each wall shape for pictures (snapshots for ParaView). Never used for
// contacts: the counts are capped so that a snapshot of a long barrel stays small.
#include <algorithm>
#include <cmath>

#include "dem/geometry/inlet_barrel.hpp"
#include "dem/geometry/mesh.hpp"
#include "dem/geometry/shapes.hpp"

namespace dem::geom {
namespace {

constexpr int kMaxAround = 96;  // divisions of a full circle
constexpr int kMaxAlong = 240;  // divisions along an axis or a radius
constexpr int kMaxHelix = 4000; // divisions along a screw flight's helix

int divisions(double length, double edge, int least, int most) {
  if (!(length > 0) || !(edge > 0)) return least;
  return std::clamp(int(std::ceil(length / edge)), least, most);
}

// Unit vectors u, w with (u, w, axis) right-handed.
void basis(const Vec3& axis, Vec3& u, Vec3& w) {
  const Vec3 a = std::abs(axis.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  u = axis.cross(a).normalized();
  w = axis.cross(u);
}

// Two triangles for the quad a-b-c-d (in order round it).
void quad(std::vector<Triangle>& out, const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  out.push_back({a, b, c});
  out.push_back({a, c, d});
}

// A surface of revolution: radius r0 at s0 to r1 at s1 about axis_point + s axis.
void revolve(std::vector<Triangle>& out, const SurfaceTiling& t, const Vec3& axis_point, const Vec3& axis, double s0,
             double r0, double s1, double r1) {
  Vec3 u, w;
  basis(axis, u, w);
  const int n_phi = divisions(2 * kPi * std::max(r0, r1), t.edge, 12, kMaxAround);
  const int n_s = divisions(std::hypot(s1 - s0, r1 - r0), t.edge, 1, kMaxAlong);
  auto at = [&](int i, int j) {
    const double f = double(j) / n_s, phi = 2 * kPi * i / n_phi;
    const double s = s0 + f * (s1 - s0), r = r0 + f * (r1 - r0);
    return Vec3(axis_point + s * axis + r * (std::cos(phi) * u + std::sin(phi) * w));
  };
  for (int i = 0; i < n_phi; ++i)
    for (int j = 0; j < n_s; ++j) quad(out, at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
}

}  // namespace

void Plane::append_triangles(const SurfaceTiling& t, std::vector<Triangle>& out) const {
  // A square patch about the clip box's centre projected on the plane, as wide as the box.
  const Vec3 mid = 0.5 * (t.clip.lo + t.clip.hi);
  const double half = 0.5 * (t.clip.hi - t.clip.lo).norm();
  const Vec3 c = mid - (mid - point_).dot(normal_) * normal_;
  Vec3 u, w;
  basis(normal_, u, w);
  quad(out, c - half * u - half * w, c + half * u - half * w, c + half * u + half * w, c - half * u + half * w);
}

void Disk::append_triangles(const SurfaceTiling& t, std::vector<Triangle>& out) const {
  Vec3 u, w;
  basis(normal_, u, w);
  const int n_phi = divisions(2 * kPi * radius_, t.edge, 12, kMaxAround);
  const int n_r = divisions(radius_ - inner_radius_, t.edge, 1, kMaxAlong);
  auto at = [&](int i, int j) {
    const double r = inner_radius_ + (radius_ - inner_radius_) * j / n_r, phi = 2 * kPi * i / n_phi;
    return Vec3(center_ + r * (std::cos(phi) * u + std::sin(phi) * w));
  };
  for (int i = 0; i < n_phi; ++i)
    for (int j = 0; j < n_r; ++j) quad(out, at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
}

template <CylinderSide kSide>
void Cylinder<kSide>::append_triangles(const SurfaceTiling& t, std::vector<Triangle>& out) const {
  revolve(out, t, axis_point_, axis_dir_, s0_, radius_, s1_, radius_);
}
template void Cylinder<CylinderSide::kInside>::append_triangles(const SurfaceTiling&, std::vector<Triangle>&) const;
template void Cylinder<CylinderSide::kOutside>::append_triangles(const SurfaceTiling&, std::vector<Triangle>&) const;

void Cone::append_triangles(const SurfaceTiling& t, std::vector<Triangle>& out) const {
  revolve(out, t, axis_point_, axis_dir_, s0_, r0_, s1_, r1_);
}

void BoxHopper::append_triangles(const SurfaceTiling&, std::vector<Triangle>& out) const {
  for (int f = 0; f < kFaceCount; ++f) quad(out, corners_[f][0], corners_[f][1], corners_[f][2], corners_[f][3]);
}

void ScrewFlight::append_triangles(const SurfaceTiling& t, std::vector<Triangle>& out) const {
  // Each face is the sheet x = c (phi - phase) + offset, phi over the turns that span
  // [x0, x1]; y = r cos(phi), z = r sin(phi) (phi = atan2(z, y)). Quads that leave
  // [x0, x1] are dropped; the rim band joins the two faces at the outer radius.
  auto point = [&](double phi, double r, double offset) {
    return Vec3(c_ * (phi - phase_) + offset, r * std::cos(phi), r * std::sin(phi));
  };
  const double span = std::abs((x1_ - x0_ + 2 * t_) / c_);
  const double phi_lo = phase_ + std::min((x0_ - t_) / c_, (x1_ + t_) / c_);
  const int n_phi = divisions(span * r_o_, t.edge, 24, kMaxHelix);
  const int n_r = divisions(r_o_ - r_s_, t.edge, 1, 16);
  const double tol = 1e-12 + 1e-9 * std::abs(x1_ - x0_);
  auto inside = [&](const Vec3& p) { return p.x() >= x0_ - tol && p.x() <= x1_ + tol; };
  for (const double offset : {0.5 * t_, -0.5 * t_}) {
    for (int i = 0; i < n_phi; ++i) {
      const double pa = phi_lo + span * i / n_phi, pb = phi_lo + span * (i + 1) / n_phi;
      for (int j = 0; j < n_r; ++j) {
        const double ra = r_s_ + (r_o_ - r_s_) * j / n_r, rb = r_s_ + (r_o_ - r_s_) * (j + 1) / n_r;
        const Vec3 a = point(pa, ra, offset), b = point(pb, ra, offset), c = point(pb, rb, offset),
                   d = point(pa, rb, offset);
        if (inside(a) && inside(b) && inside(c) && inside(d)) quad(out, a, b, c, d);
      }
    }
  }
  for (int i = 0; i < n_phi; ++i) {
    const double pa = phi_lo + span * i / n_phi, pb = phi_lo + span * (i + 1) / n_phi;
    const Vec3 a = point(pa, r_o_, -0.5 * t_), b = point(pb, r_o_, -0.5 * t_), c = point(pb, r_o_, 0.5 * t_),
               d = point(pa, r_o_, 0.5 * t_);
    if (inside(a) && inside(b) && inside(c) && inside(d)) quad(out, a, b, c, d);
  }
}

void InletBarrel::append_triangles(const SurfaceTiling& t, std::vector<Triangle>& out) const {
  const int n_phi = divisions(2 * kPi * radius_, t.edge, 12, kMaxAround);
  const int n_s = divisions(s1_ - s0_, t.edge, 1, kMaxAlong);
  auto at = [&](int i, int j) {
    const double s = s0_ + (s1_ - s0_) * j / n_s, phi = 2 * kPi * i / n_phi;
    return Vec3(axis_point_ + s * axis_dir_ + radius_ * (std::cos(phi) * e1_ + std::sin(phi) * e2_));
  };
  for (int i = 0; i < n_phi; ++i)
    for (int j = 0; j < n_s; ++j) {
      const double s_mid = s0_ + (s1_ - s0_) * (j + 0.5) / n_s, phi_mid = 2 * kPi * (i + 0.5) / n_phi;
      if (!in_window(s_mid, phi_mid)) quad(out, at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
    }
}

void TriangleMesh::append_triangles(const SurfaceTiling&, std::vector<Triangle>& out) const {
  for (const Tri& t : tris_) out.push_back({t.a, t.b, t.c});
}

}  // namespace dem::geom
