#pragma once
// `demctl recheck`: results stored under another physics version than the server's are
// stale (the cache never answers with them). Recheck re-runs a sample of them, same spec
// and seed, under the current physics and shows old against new, so a lab can see how
// far a physics change moved its stored numbers before it re-runs a whole study.
#include <cstdint>
#include <string>
#include <vector>

#include "loop_commands.hpp"

namespace dem::client {

struct RecheckOptions {
  int64_t sweep_id = 0;              // 0: stale jobs anywhere in the database
  int sample = 3;                    // jobs re-run, spread evenly over the stale ones
  std::vector<std::string> columns;  // result fields compared; empty: each kind's headline ones
  std::string owner;
  bool list_only = false;            // count and list the stale jobs, run nothing
};

int recheck_command(Connection& c, const RecheckOptions& options);

}  // namespace dem::client
