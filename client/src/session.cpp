#include "session.hpp"

#include <cstdlib>

#include "job_commands.hpp"

namespace dem::client {

std::vector<std::unique_ptr<Command>> data_commands();  // data_commands.cpp

int exit_for(const grpc::Status& st) {
  switch (st.error_code()) {
    case grpc::StatusCode::OK: return kExitOk;
    case grpc::StatusCode::INVALID_ARGUMENT: return kExitUsage;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED: return kExitUnreachable;
    case grpc::StatusCode::NOT_FOUND: return kExitNotFound;
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return kExitBusy;
    case grpc::StatusCode::FAILED_PRECONDITION: return kExitPrecondition;
    case grpc::StatusCode::CANCELLED: return kExitCancelled;
    case grpc::StatusCode::UNAUTHENTICATED: return kExitUnauthenticated;
    case grpc::StatusCode::PERMISSION_DENIED: return kExitDenied;
    case grpc::StatusCode::ALREADY_EXISTS: return kExitExists;
    default: return kExitServerError;
  }
}

int exit_for_state(v1::JobState s) {
  if (s == v1::JOB_STATE_FAILED) return kExitJobFailed;
  if (s == v1::JOB_STATE_CANCELLED) return kExitCancelled;
  return kExitOk;
}

std::string Session::owner(const std::string& given) const {
  if (!given.empty() || has_token) return given;
  const char* user = std::getenv("USER");
  return user != nullptr ? user : "";
}

std::vector<std::unique_ptr<Command>> all_commands() {
  auto table = job_commands();
  for (auto& c : data_commands()) table.push_back(std::move(c));
  return table;
}

}  // namespace dem::client
