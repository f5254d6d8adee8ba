#include "dem/server/sweep.hpp"

#include <limits>
#include <set>

#include "dem/server/params_text.hpp"

namespace dem::server {

namespace {

// Every replicate of one point: seeds base.seed, base.seed + 1, ...
void add_replicates(SweepMember point, int replicates, uint64_t base_seed, std::vector<SweepMember>& members) {
  for (int r = 0; r < replicates; ++r) {
    SweepMember m = point;
    m.replicate = r;
    m.spec.set_seed(base_seed + static_cast<uint64_t>(r));
    members.push_back(std::move(m));
  }
}

// An explicit list of points: each point's keys are Params fields, its values parse.
Result<std::vector<SweepMember>> expand_points(const v1::SubmitSweepRequest& req, int replicates, int max_jobs) {
  if (static_cast<int64_t>(req.points_size()) * replicates > max_jobs) {
    return invalid("points", "the sweep has more than " + std::to_string(max_jobs) +
                                 " jobs (the server's per-sweep limit)");
  }
  std::vector<SweepMember> members;
  members.reserve(static_cast<size_t>(req.points_size() * replicates));
  const uint64_t base_seed = req.base().seed() == 0 ? 1 : req.base().seed();
  for (int i = 0; i < req.points_size(); ++i) {
    const std::string at = "points[" + std::to_string(i) + "]";
    SweepMember point;
    point.spec = req.base();
    // Sorted keys, so a point's error names the same key whatever the map's order.
    const std::map<std::string, std::string> values(req.points(i).values().begin(), req.points(i).values().end());
    for (const auto& [key, value] : values) {
      if (!is_param(key)) return invalid(at + ".values", "unknown parameter \"" + key + "\"");
      if (auto o = set_param(*point.spec.mutable_params(), key, value, at + ".values[" + key + "]"); !o.ok())
        return o.error();
      point.point[key] = value;
    }
    add_replicates(std::move(point), replicates, base_seed, members);
  }
  return members;
}

}  // namespace

Result<std::vector<SweepMember>> expand_sweep(const v1::SubmitSweepRequest& req, int max_jobs) {
  const int replicates = req.replicates() == 0 ? 1 : req.replicates();
  if (replicates < 0 || replicates > max_jobs) {
    return invalid("replicates", "replicates must be 1.." + std::to_string(max_jobs) + ", got " +
                                     std::to_string(req.replicates()));
  }
  // Replicate seeds are base, base + 1, ...: none may wrap past 2^64 - 1 to 0 (= no seed).
  if (req.base().seed() > std::numeric_limits<uint64_t>::max() - static_cast<uint64_t>(replicates - 1))
    return invalid("base.seed", "base seed " + std::to_string(req.base().seed()) + " with " +
                                    std::to_string(replicates) + " replicates passes 2^64 - 1; use a seed below " +
                                    std::to_string(std::numeric_limits<uint64_t>::max() - uint64_t(replicates - 1)));
  if (req.axes_size() > 0 && req.points_size() > 0)
    return invalid("points", "give axes (a cartesian product) or points (an explicit list), not both");
  if (req.points_size() > 0) return expand_points(req, replicates, max_jobs);
  if (req.axes_size() == 0) return invalid("axes", "a sweep needs at least one --vary axis (or explicit points)");
  std::set<std::string> seen;
  int64_t total = replicates;
  for (int i = 0; i < req.axes_size(); ++i) {
    const auto& axis = req.axes(i);
    const std::string at = "axes[" + std::to_string(i) + "]";
    if (!is_param(axis.param()))
      return invalid(at + ".param", "unknown parameter \"" + axis.param() + "\"");
    if (!seen.insert(axis.param()).second)
      return invalid(at + ".param", "parameter " + axis.param() + " is swept twice");
    if (axis.values_size() == 0) return invalid(at + ".values", "axis " + axis.param() + " has no values");
    for (int j = 0; j < axis.values_size(); ++j) {
      v1::Params scratch;
      if (auto o = set_param(scratch, axis.param(), axis.values(j),
                             at + ".values[" + std::to_string(j) + "]");
          !o.ok())
        return o.error();
    }
    // Checked per axis so the product cannot overflow before it is compared.
    total *= axis.values_size();
    if (total > max_jobs) {
      return invalid("axes", "the sweep has more than " + std::to_string(max_jobs) +
                                 " jobs (the server's per-sweep limit)");
    }
  }

  std::vector<SweepMember> members;
  members.reserve(static_cast<size_t>(total));
  std::vector<int> index(static_cast<size_t>(req.axes_size()), 0);
  const uint64_t base_seed = req.base().seed() == 0 ? 1 : req.base().seed();
  for (;;) {
    SweepMember point;
    point.spec = req.base();
    for (int i = 0; i < req.axes_size(); ++i) {
      const auto& axis = req.axes(i);
      const std::string& value = axis.values(index[static_cast<size_t>(i)]);
      (void)set_param(*point.spec.mutable_params(), axis.param(), value, "");  // validated above
      point.point[axis.param()] = value;
    }
    add_replicates(std::move(point), replicates, base_seed, members);
    // Odometer over the axes, last axis fastest.
    int k = req.axes_size() - 1;
    while (k >= 0 && ++index[static_cast<size_t>(k)] == req.axes(k).values_size()) {
      index[static_cast<size_t>(k)] = 0;
      --k;
    }
    if (k < 0) break;
  }
  return members;
}

}  // namespace dem::server
