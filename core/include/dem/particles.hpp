#pragma once
// Particle state as a structure of arrays: one contiguous array per quantity, so the
// force and integration loops stream through memory.
#include <cstdint>
#include <vector>

#include "dem/storage.hpp"
#include "dem/types.hpp"

namespace dem {

struct Particles {
  std::vector<Vec3> x;            // position, m
  std::vector<Vec3> v;            // velocity, m/s
  std::vector<Vec3> w;            // angular velocity, rad/s
  std::vector<Vec3> f;            // force, N (gravity included)
  std::vector<Vec3> t;            // torque, N m
  std::vector<double> radius;     // m
  std::vector<double> mass;       // kg
  std::vector<double> inv_mass;   // 1/kg (0 for a removed particle awaiting compaction)
  std::vector<double> inv_inertia;// 1/(kg m²), solid sphere I = 2/5 m R²
  std::vector<std::int64_t> id;   // persistent identity (insertion order), survives reordering

  std::size_t size() const { return x.size(); }

  void push_back(const Vec3& pos, const Vec3& vel, double r, double density, std::int64_t pid) {
    const double m = density * 4.0 / 3.0 * kPi * r * r * r;
    x.push_back(pos);
    v.push_back(vel);
    w.push_back(Vec3::Zero());
    f.push_back(Vec3::Zero());
    t.push_back(Vec3::Zero());
    radius.push_back(r);
    mass.push_back(m);
    inv_mass.push_back(1.0 / m);
    inv_inertia.push_back(1.0 / (0.4 * m * r * r));
    id.push_back(pid);
  }

  // Reorders (and drops) particles: afterwards particle a is the former new_to_old[a].
  void apply_permutation(const std::vector<std::uint32_t>& new_to_old) {
    Particles spare;
    apply_permutation(new_to_old, spare);
  }
  // The same, built in `spare`'s arrays, which take the old ones back: called again with
  // the same spare, it keeps its memory (dem/storage.hpp).
  void apply_permutation(const std::vector<std::uint32_t>& new_to_old, Particles& spare) {
    permute(x, new_to_old, spare.x);
    permute(v, new_to_old, spare.v);
    permute(w, new_to_old, spare.w);
    permute(f, new_to_old, spare.f);
    permute(t, new_to_old, spare.t);
    permute(radius, new_to_old, spare.radius);
    permute(mass, new_to_old, spare.mass);
    permute(inv_mass, new_to_old, spare.inv_mass);
    permute(inv_inertia, new_to_old, spare.inv_inertia);
    permute(id, new_to_old, spare.id);
  }

  template <class T>
  static void permute(std::vector<T>& a, const std::vector<std::uint32_t>& new_to_old, std::vector<T>& out) {
    resize_keeping(out, new_to_old.size());
    for (std::size_t k = 0; k < new_to_old.size(); ++k) out[k] = a[new_to_old[k]];
    a.swap(out);
  }
};

}  // namespace dem
