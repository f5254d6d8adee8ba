#include "dem/server/params_text.hpp"

#include <algorithm>
#include <cctype>

#include "dem/jobs/params_text.hpp"

namespace dem::server {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

}  // namespace

std::string state_name(v1::JobState state) {
  switch (state) {
    case v1::JOB_STATE_QUEUED: return "QUEUED";
    case v1::JOB_STATE_RUNNING: return "RUNNING";
    case v1::JOB_STATE_SUCCEEDED: return "SUCCEEDED";
    case v1::JOB_STATE_FAILED: return "FAILED";
    case v1::JOB_STATE_CANCELLED: return "CANCELLED";
    default: return "UNSPECIFIED";
  }
}

Result<v1::JobState> parse_state(std::string_view text) {
  std::string t = lower(text);
  if (t.rfind("job_state_", 0) == 0) t = t.substr(10);
  if (t == "queued") return v1::JOB_STATE_QUEUED;
  if (t == "running") return v1::JOB_STATE_RUNNING;
  if (t == "succeeded") return v1::JOB_STATE_SUCCEEDED;
  if (t == "failed") return v1::JOB_STATE_FAILED;
  if (t == "cancelled" || t == "canceled") return v1::JOB_STATE_CANCELLED;
  return invalid("state", "unknown job state \"" + std::string(text) +
                              "\" (queued, running, succeeded, failed, cancelled)");
}

bool is_terminal(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
}

}  // namespace dem::server
