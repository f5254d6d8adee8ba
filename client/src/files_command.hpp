#pragma once
// demctl files: a job's snapshot files (JobSpec.snapshots) from demd into a folder, each
// resumed from what the folder already holds, so a broken transfer goes on where it
// stopped. The folder then opens in ParaView (snapshots.pvd).
#include <cstdint>
#include <string>

#include "loop_commands.hpp"

namespace dem::client {

struct FilesOptions {
  int64_t job_id = 0;
  std::string out_dir;  // "" = job-<id>
  bool list_only = false;
};

int files_command(Connection& c, const FilesOptions& options);

}  // namespace dem::client
