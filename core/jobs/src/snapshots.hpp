#pragma once
// Snapshots of a running job for ParaView, in one folder:
//   particles_<step>.vtp  the particles at each snapshot
//   walls_<step>.vtp      the turning walls (the screw) at that step's angle
//   walls_fixed.vtp       the walls that never move, once
//   snapshots.pvd         the time series of them all, rewritten after every snapshot,
//                         so that a job stopped half way leaves a series ParaView opens
//   snapshots.index       "step time" per snapshot: a resumed job takes the series up
//                         from its checkpoint's step (later entries are written again)
// Every file is written to NAME.tmp and renamed, so a reader never sees half a file.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "dem/geometry/surface.hpp"
#include "dem/system.hpp"

namespace dem::jobs::detail {

class SnapshotWriter {
 public:
  // A snapshot every `every_s` simulated seconds (from t = 0) or every `every_steps`
  // steps; neither, or an empty dir: no snapshots.
  SnapshotWriter(std::string dir, double every_s, std::int64_t every_steps);

  bool enabled() const { return !dir_.empty() && (every_s_ > 0 || every_steps_ > 0); }
  // Walls the job will turn (the screw starts once the hopper is full); walls already
  // moving at the first snapshot are taken as turning anyway.
  void set_turning_walls(std::vector<int> walls) { turning_ = std::move(walls); }
  // Called after every step (and once before the first): writes a snapshot when one is due.
  Status after_step(const System& sys);
  int written() const { return written_; }

 private:
  Status start(const System& sys);
  Status write(const System& sys);
  Status write_index_and_series() const;

  std::string dir_;
  double every_s_ = 0;
  std::int64_t every_steps_ = 0;
  bool started_ = false;
  std::int64_t next_index_ = 0;  // the next snapshot is at next_index_ * every_s_
  std::vector<std::vector<geom::Triangle>> body_;  // each moving wall's body-frame triangles
  std::vector<int> moving_;                         // their wall numbers
  std::vector<int> turning_;                        // set_turning_walls
  bool have_fixed_ = false;
  std::vector<std::pair<std::int64_t, double>> index_;  // (step, time) of each snapshot
  int written_ = 0;
};

}  // namespace dem::jobs::detail
