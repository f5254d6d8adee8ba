#pragma once
// A sweep is the cartesian product of its axes (or an explicit list of points) times its
// replicates: every combination of values, each run with seeds base.seed, base.seed + 1, ... (base 1 when unset, so
// that replicate 0 never shares a seed with an unseeded default).
#include <map>
#include <string>
#include <vector>

#include "dem/server/errors.hpp"
#include "dem/v1/service.pb.h"

namespace dem::server {

struct SweepMember {
  v1::JobSpec spec;                               // base with the point's params and seed
  std::map<std::string, std::string> point;       // param -> value text
  int replicate = 0;
};

// Validates axes or points and size (empty, unknown or repeated parameter, unparsable
// value, both axes and points, more than max_jobs jobs: INVALID_ARGUMENT naming the
// field) and expands.
Result<std::vector<SweepMember>> expand_sweep(const v1::SubmitSweepRequest& request, int max_jobs);

}  // namespace dem::server
