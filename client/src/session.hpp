#pragma once
// What every demctl command shares: the exit codes scripts rely on (docs/service.md), the
// connection to demd, and the Command interface of the command table (commands.cpp).
// main() parses the global options, connects, and runs the one command chosen.
#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <string>
#include <vector>

#include "dem/v1/service.grpc.pb.h"
#include "loop_commands.hpp"

namespace dem::client {

inline constexpr int kExitOk = 0;
inline constexpr int kExitJobFailed = 1;         // a job (or a job of the sweep) FAILED; a loop run failed
inline constexpr int kExitUsage = 2;             // bad command line or INVALID_ARGUMENT
inline constexpr int kExitUnreachable = 3;       // UNAVAILABLE / DEADLINE_EXCEEDED
inline constexpr int kExitNotFound = 4;          // NOT_FOUND
inline constexpr int kExitBusy = 5;              // RESOURCE_EXHAUSTED (queue full; retry later)
inline constexpr int kExitCancelled = 6;         // a waited-for job was CANCELLED
inline constexpr int kExitPrecondition = 7;      // FAILED_PRECONDITION (e.g. alpha of a repose sweep)
inline constexpr int kExitServerError = 8;       // any other server error
inline constexpr int kExitUnauthenticated = 9;   // UNAUTHENTICATED: no or bad token (or TLS setup refused)
inline constexpr int kExitDenied = 10;           // PERMISSION_DENIED: the token's role may not do this
inline constexpr int kExitExists = 11;           // ALREADY_EXISTS: e.g. a dataset name that is taken

// The exit code of a failed call, and of a job's final state.
int exit_for(const grpc::Status& st);
// How long a client that follows stored work waits for a server that went away (a restart).
inline constexpr double kReconnectS = 900;
// The server could not be reached or went down mid-call (a restart): worth waiting for.
inline bool server_gone_away(const grpc::Status& st) {
  return st.error_code() == grpc::StatusCode::UNAVAILABLE || st.error_code() == grpc::StatusCode::CANCELLED;
}
int exit_for_state(v1::JobState s);

// A command's view of the session: the connection and who it runs for.
struct Session {
  Connection& conn;
  bool has_token = false;    // with a token the server knows who we are
  std::string command_line;  // recorded with what a command stores (loop reports, emulators)
  // `given`, else $USER when no token says who submits.
  std::string owner(const std::string& given) const;
};

// One row of demctl's command table: its name and help, its options (added to its own
// subcommand before parsing, bound to the command's members) and what it runs.
class Command {
 public:
  virtual ~Command() = default;
  virtual const char* name() const = 0;
  virtual const char* help() const = 0;
  virtual void add_options(CLI::App& sub) = 0;
  virtual int run(Session& s) = 0;
};

// The table, in the order of `demctl --help`.
std::vector<std::unique_ptr<Command>> all_commands();

}  // namespace dem::client
