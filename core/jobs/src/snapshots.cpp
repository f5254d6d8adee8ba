#include "snapshots.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include "dem/io.hpp"

namespace dem::jobs::detail {
namespace {

std::string step_name(const char* stem, std::int64_t step) {
  char name[64];
  std::snprintf(name, sizeof name, "%s_%09lld.vtp", stem, static_cast<long long>(step));
  return name;
}

}  // namespace

SnapshotWriter::SnapshotWriter(std::string dir, double every_s, std::int64_t every_steps)
    : dir_(std::move(dir)), every_s_(every_s), every_steps_(every_steps) {}

Status SnapshotWriter::start(const System& sys) {
  started_ = true;
  const std::filesystem::path dir(dir_);
  // Take up an earlier attempt's series where this one starts (its checkpoint's step).
  if (std::ifstream in(dir / "snapshots.index"); in) {
    std::int64_t step = 0;
    double time = 0;
    while (in >> step >> time)
      if (step < sys.step_count()) index_.emplace_back(step, time);
  }
  geom::SurfaceTiling tiling;
  tiling.clip = geom::Aabb{sys.config().domain_lo, sys.config().domain_hi};
  std::vector<geom::Triangle> fixed;
  std::vector<std::int32_t> fixed_wall;
  for (std::size_t w = 0; w < sys.walls().size(); ++w) {
    const Wall& wall = sys.walls()[w];
    auto tris = io::wall_body_triangles(wall, tiling);
    const bool turning = std::find(turning_.begin(), turning_.end(), int(w)) != turning_.end();
    if (turning || wall.motion.moving() || sys.wall_angle(int(w)) != 0) {
      moving_.push_back(int(w));
      body_.push_back(std::move(tris));
    } else {
      fixed.insert(fixed.end(), tris.begin(), tris.end());
      fixed_wall.resize(fixed.size(), std::int32_t(w));
    }
  }
  have_fixed_ = !fixed.empty();
  if (have_fixed_)
    if (Status s = io::write_triangles_vtp((dir / "walls_fixed.vtp").string(), fixed, fixed_wall, 0.0); !s.ok())
      return s;
  if (every_s_ > 0) next_index_ = std::int64_t(std::ceil(sys.time() / every_s_ - 1e-9));
  return Status::Ok();
}

Status SnapshotWriter::after_step(const System& sys) {
  if (!enabled()) return Status::Ok();
  if (!started_)
    if (Status s = start(sys); !s.ok()) return s;
  bool due = false;
  if (every_steps_ > 0) due = sys.step_count() % every_steps_ == 0;
  if (every_s_ > 0 && sys.time() >= double(next_index_) * every_s_ - 0.5 * sys.config().dt) {
    due = true;
    next_index_ = std::int64_t(std::floor(sys.time() / every_s_ + 0.5)) + 1;
  }
  return due ? write(sys) : Status::Ok();
}

Status SnapshotWriter::write(const System& sys) {
  const std::filesystem::path dir(dir_);
  const std::int64_t step = sys.step_count();
  if (Status s = io::write_particles_vtp((dir / step_name("particles", step)).string(), sys.particles(), sys.time());
      !s.ok())
    return s;
  if (!moving_.empty()) {
    std::vector<geom::Triangle> tris;
    std::vector<std::int32_t> wall;
    for (std::size_t k = 0; k < moving_.size(); ++k) {
      const int w = moving_[k];
      const auto at = io::wall_triangles_at(body_[k], sys.walls()[std::size_t(w)].motion, sys.wall_angle(w));
      tris.insert(tris.end(), at.begin(), at.end());
      wall.resize(tris.size(), std::int32_t(w));
    }
    if (Status s = io::write_triangles_vtp((dir / step_name("walls", step)).string(), tris, wall, sys.time()); !s.ok())
      return s;
  }
  index_.emplace_back(step, sys.time());
  ++written_;
  return write_index_and_series();
}

Status SnapshotWriter::write_index_and_series() const {
  const std::filesystem::path dir(dir_);
  const Status indexed = io::write_file_atomically((dir / "snapshots.index").string(), [&](std::ostream& out) {
    out << std::setprecision(17);
    for (const auto& [step, time] : index_) out << step << " " << time << "\n";
  });
  if (!indexed.ok()) return indexed;
  std::vector<io::PvdEntry> entries;
  for (const auto& [step, time] : index_) {
    entries.push_back({time, 0, step_name("particles", step)});
    if (have_fixed_) entries.push_back({time, 1, "walls_fixed.vtp"});
    if (!moving_.empty()) entries.push_back({time, 2, step_name("walls", step)});
  }
  return io::write_pvd((dir / "snapshots.pvd").string(), entries);
}

}  // namespace dem::jobs::detail
