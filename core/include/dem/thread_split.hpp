#pragma once
// Contiguous runs of particles, one per thread, whose bounds follow the work: after each
// step the bounds move towards where the threads would have taken equally long. Used
// where a loop's cost per particle is uneven and clusters in index order (particles in
// contact with a wall, under a bed) and where each particle's data should stay with one
// thread's cache, so that dealing out small chunks is not an option. The split decides
// only who computes what, never a result.
#include <cstddef>
#include <utility>
#include <vector>

namespace dem {

class ThreadSplit {
 public:
  // `bounds`: parts + 1 fractions of the particle count, 0 first, 1 last, ascending.
  void reset(const std::vector<double>& bounds);
  int parts() const { return int(seconds_.size()); }
  const std::vector<double>& bounds() const { return bounds_; }

  // Run [first, second) of n particles for thread t of a team of `team`; a team smaller
  // than the split gives its last thread the remaining runs.
  std::pair<std::size_t, std::size_t> range(int t, int team, std::size_t n) const;
  // How long thread t took on its run this step (each thread writes its own entry).
  void record(int t, double seconds) { seconds_[std::size_t(t)] = seconds; }
  // Moves each bound halfway towards where the threads would have taken equally long,
  // taking each thread's time as spread evenly over its run; then forgets the times.
  void rebalance();

 private:
  std::vector<double> bounds_;
  std::vector<double> seconds_;
  std::vector<double> next_;  // scratch for rebalance()
};

}  // namespace dem
