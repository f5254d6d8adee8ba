#include "dem/thread_split.hpp"

#include <algorithm>
#include <cmath>

namespace dem {

void ThreadSplit::reset(const std::vector<double>& bounds) {
  bounds_ = bounds;
  seconds_.assign(bounds_.size() > 1 ? bounds_.size() - 1 : 0, 0.0);
}

std::pair<std::size_t, std::size_t> ThreadSplit::range(int t, int team, std::size_t n) const {
  const int count = parts();
  if (team <= 1 || count < 1) return {0, t == 0 ? n : 0};
  auto at = [&](int share) {
    return share >= count ? n : std::min(n, std::size_t(std::llround(bounds_[std::size_t(share)] * double(n))));
  };
  return {at(t), at(t + 1 == team ? count : t + 1)};
}

void ThreadSplit::rebalance() {
  const std::size_t count = seconds_.size();
  if (count < 2) return;
  double total = 0;
  for (double s : seconds_) total += s;
  if (!(total > 0)) return;
  std::vector<double>& next = next_;  // kept: no allocation per step
  next.resize(bounds_.size());
  next.front() = 0.0;
  next.back() = 1.0;
  std::size_t p = 0;
  double before = 0;  // time of the runs before run p
  for (std::size_t q = 1; q < count; ++q) {
    const double target = total * double(q) / double(count);
    while (p + 1 < count && before + seconds_[p] < target) before += seconds_[p++];
    const double within = seconds_[p] > 0 ? (target - before) / seconds_[p] : 0.5;
    const double ideal = bounds_[p] + (bounds_[p + 1] - bounds_[p]) * std::clamp(within, 0.0, 1.0);
    next[q] = bounds_[q] + 0.5 * (ideal - bounds_[q]);
  }
  for (std::size_t q = 1; q < count; ++q) next[q] = std::clamp(next[q], next[q - 1], 1.0);
  bounds_.swap(next);
  std::fill(seconds_.begin(), seconds_.end(), 0.0);
}

}  // namespace dem
