// Checkpoint files: the complete dynamic state of a System, so that a resumed run follows
// the very same trajectory, bit for bit, as one that ran through.
//
// Layout: magic "DEMCKPT\0", format version, a fingerprint of the set-up (counts of walls,
// inserters, outlets, counters and the time step) and then each array as
// (uint64 count, raw little-endian values). Written to PATH.tmp and renamed, so a crash
// while writing leaves the previous checkpoint intact.
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "dem/system.hpp"

namespace dem {
namespace {

constexpr char kMagic[8] = {'D', 'E', 'M', 'C', 'K', 'P', 'T', '\0'};
// 3: inserters keep their skipped count; 4: pair forces in partner-ordered slots;
// 5: wall lists carried over pair rebuilds (their margin, travel bound, clearances);
// 6: the cell grid's axis order
constexpr std::uint32_t kFormatVersion = 6;

class Writer {
 public:
  explicit Writer(std::ofstream& out) : out_(out) {}
  template <class T> void pod(const T& v) { out_.write(reinterpret_cast<const char*>(&v), sizeof(T)); }
  template <class T> void vec(const std::vector<T>& v) {
    pod<std::uint64_t>(v.size());
    if (!v.empty()) out_.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
  }

 private:
  std::ofstream& out_;
};

class Reader {
 public:
  explicit Reader(std::ifstream& in) : in_(in) {}
  template <class T> bool pod(T& v) { return bool(in_.read(reinterpret_cast<char*>(&v), sizeof(T))); }
  template <class T> bool vec(std::vector<T>& v) {
    std::uint64_t n = 0;
    if (!pod(n)) return false;
    constexpr std::uint64_t kMaxElements = std::uint64_t(1) << 34;  // refuse absurd sizes from a corrupt file
    if (n > kMaxElements) return false;
    v.resize(n);
    return n == 0 || bool(in_.read(reinterpret_cast<char*>(v.data()), std::streamsize(n * sizeof(T))));
  }

 private:
  std::ifstream& in_;
};

}  // namespace

Status System::save_checkpoint(const std::string& path) const {
  sum_wall_loads();  // the loads are saved summed
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return Error{Error::Code::kIo, "checkpoint_path", "cannot write checkpoint file " + tmp};
    Writer w(out);
    out.write(kMagic, sizeof(kMagic));
    w.pod(kFormatVersion);
    w.pod<std::uint64_t>(walls_.size());
    w.pod<std::uint64_t>(inserters_.size());
    w.pod<std::uint64_t>(deletions_.size());
    w.pod<std::uint64_t>(planes_.size());
    w.pod(cfg_.dt);
    w.pod(time_);
    w.pod(stats_);
    w.pod(parked_);
    w.pod(next_id_);
    w.pod(max_radius_);
    w.pod(min_mass_);
    w.pod<std::uint8_t>(uniform_);
    w.pod(uniform_radius_);
    w.pod(uniform_mass_);
    w.pod<std::uint64_t>(n_at_build_);
    w.pod<std::uint8_t>(lists_valid_);
    w.pod<std::uint8_t>(forces_valid_);
    w.vec(p_.x); w.vec(p_.v); w.vec(p_.w); w.vec(p_.f); w.vec(p_.t);
    w.vec(p_.radius); w.vec(p_.mass); w.vec(p_.inv_mass); w.vec(p_.inv_inertia); w.vec(p_.id);
    w.vec(x_at_build_);
    w.pod(grid_);
    w.vec(pairs_.offsets); w.vec(pairs_.partner);
#define DEM_HISTORY_WRITE(T, name, life) w.vec(pairs_.name);
    DEM_CONTACT_HISTORY(DEM_HISTORY_WRITE)
#undef DEM_HISTORY_WRITE
    w.vec(pairs_.active); w.vec(pairs_.gather_slot);
    w.vec(pairs_.slot_force); w.vec(pairs_.slot_torque_neg); w.vec(pairs_.rev_offsets);
    w.vec(wall_angle_); w.vec(wall_angle_at_build_);
    w.vec(wall_list_margin_); w.vec(wall_list_drift_);
    w.pod<std::uint8_t>(wall_lists_stale_);
    for (std::size_t k = 0; k < walls_.size(); ++k) {
      w.vec(wall_lists_[k].particle);
      w.vec(wall_lists_[k].clearance);
      w.vec(wall_lists_[k].x_build);
      w.vec(wall_load_parts_[k]);
      w.pod(wall_loads_[k]);
    }
    w.vec(wall_slots_);
    for (const Inserter& ins : inserters_) {
      w.pod(ins.rng.state());
      w.pod(ins.inserted);
      w.pod(ins.skipped);
      w.pod(ins.next_time);
    }
    for (const auto& log : deletion_logs_) w.vec(log);
    for (const auto& log : plane_logs_) w.vec(log);
    out.flush();
    if (!out) return Error{Error::Code::kIo, "checkpoint_path", "failed writing checkpoint file " + tmp};
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Error{Error::Code::kIo, "checkpoint_path", "cannot rename " + tmp + " to " + path + ": " + ec.message()};
  return Status::Ok();
}

Status System::load_checkpoint(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{Error::Code::kIo, "checkpoint_path", "cannot open checkpoint file " + path};
  auto corrupt = [&](const std::string& what) {
    return Status(Error{Error::Code::kIo, "checkpoint_path", "checkpoint " + path + " is not usable: " + what});
  };
  char magic[8];
  if (!in.read(magic, 8) || std::memcmp(magic, kMagic, 8) != 0) return corrupt("not a checkpoint file");
  Reader r(in);
  std::uint32_t version = 0;
  if (!r.pod(version) || version != kFormatVersion) return corrupt("unsupported format version");
  std::uint64_t nw = 0, ni = 0, nd = 0, np = 0;
  double dt = 0;
  if (!r.pod(nw) || !r.pod(ni) || !r.pod(nd) || !r.pod(np) || !r.pod(dt)) return corrupt("truncated header");
  if (nw != walls_.size() || ni != inserters_.size() || nd != deletions_.size() || np != planes_.size() ||
      dt != cfg_.dt)
    return corrupt("it was written by a different set-up (walls, inserters, outlets, counters or time step differ)");
  std::uint64_t n_at_build = 0;
  std::uint8_t lists_valid = 0, forces_valid = 0, uniform = 0;
  bool ok = r.pod(time_) && r.pod(stats_) && r.pod(parked_) && r.pod(next_id_) && r.pod(max_radius_) &&
            r.pod(min_mass_) && r.pod(uniform) && r.pod(uniform_radius_) && r.pod(uniform_mass_) && r.pod(n_at_build) && r.pod(lists_valid) && r.pod(forces_valid);
  ok = ok && r.vec(p_.x) && r.vec(p_.v) && r.vec(p_.w) && r.vec(p_.f) && r.vec(p_.t) && r.vec(p_.radius) &&
       r.vec(p_.mass) && r.vec(p_.inv_mass) && r.vec(p_.inv_inertia) && r.vec(p_.id) && r.vec(x_at_build_);
  ok = ok && r.pod(grid_) && r.vec(pairs_.offsets) && r.vec(pairs_.partner) &&
#define DEM_HISTORY_READ(T, name, life) r.vec(pairs_.name) &&
       DEM_CONTACT_HISTORY(DEM_HISTORY_READ)
#undef DEM_HISTORY_READ
       r.vec(pairs_.active) && r.vec(pairs_.gather_slot) &&
       r.vec(pairs_.slot_force) && r.vec(pairs_.slot_torque_neg) && r.vec(pairs_.rev_offsets);
  std::uint8_t wall_lists_stale = 1;
  ok = ok && r.vec(wall_angle_) && r.vec(wall_angle_at_build_) && r.vec(wall_list_margin_) &&
       r.vec(wall_list_drift_) && r.pod(wall_lists_stale);
  ok = ok && wall_angle_.size() == walls_.size() && wall_list_margin_.size() == walls_.size() &&
       wall_list_drift_.size() == walls_.size();
  for (std::size_t k = 0; ok && k < walls_.size(); ++k)
    ok = r.vec(wall_lists_[k].particle) && r.vec(wall_lists_[k].clearance) && r.vec(wall_lists_[k].x_build) &&
         wall_lists_[k].clearance.size() == wall_lists_[k].particle.size() &&
         wall_lists_[k].x_build.size() == wall_lists_[k].particle.size() && r.vec(wall_load_parts_[k]) &&
         r.pod(wall_loads_[k]);
  ok = ok && r.vec(wall_slots_);
  for (Inserter& ins : inserters_) {
    std::array<std::uint64_t, 4> st{};
    ok = ok && r.pod(st) && r.pod(ins.inserted) && r.pod(ins.skipped) && r.pod(ins.next_time);
    ins.rng.set_state(st);
  }
  for (auto& log : deletion_logs_) ok = ok && r.vec(log);
  for (auto& log : plane_logs_) ok = ok && r.vec(log);
  if (!ok) return corrupt("truncated or damaged");
  const std::size_t n = p_.x.size();
  if (p_.v.size() != n || p_.id.size() != n || x_at_build_.size() != n || wall_slots_.size() != n * kWallSlots ||
      pairs_.offsets.size() != (n_at_build == n ? n + 1 : pairs_.offsets.size()))
    return corrupt("array sizes disagree");
  pairs_.restored();
  n_at_build_ = n_at_build;
  uniform_ = uniform;
  lists_valid_ = lists_valid;
  forces_valid_ = forces_valid;
  wall_loads_stale_ = false;  // read summed
  wall_lists_stale_ = wall_lists_stale != 0;
  return Status::Ok();
}

}  // namespace dem
