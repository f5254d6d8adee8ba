#pragma once
// demctl's job commands (job_commands.cpp) and the two ways to follow work, shared by
// every command that waits: one job's stream, one sweep's bar.
#include <cstdio>
#include <memory>
#include <vector>

#include "session.hpp"

namespace dem::client {

// Follows a job until it ends: on a terminal one redrawn bar with ETA, piped one plain
// line per state change or whole percent. The exit code of its final state.
int watch_job(Connection& c, int64_t id, FILE* out, v1::Job* final_job);
// Follows a sweep until every job has ended (done/running/queued and an ETA).
int watch_sweep(Connection& c, int64_t sweep_id);

std::vector<std::unique_ptr<Command>> job_commands();

}  // namespace dem::client
