#pragma once
// Who may do what. Bearer tokens map to a user and a role; the server keeps only a salted
// SHA-256 of each token (tokens table), so a copy of the database does not give access.
//
//   reader     reads: jobs, sweeps, results, watch, alpha, datasets
//   submitter  also submits jobs and sweeps, cancels its own, imports datasets
//   admin      also cancels anyone's jobs and deletes jobs
#include <optional>
#include <string>
#include <string_view>

namespace dem::server {

enum class Role { kReader = 1, kSubmitter = 2, kAdmin = 3 };

std::string role_name(Role role);                       // "reader", "submitter", "admin"
std::optional<Role> parse_role(std::string_view text);  // exact lower-case names

struct Principal {
  std::string user;
  Role role = Role::kReader;
  int64_t token_id = 0;  // 0 without tokens
};

// The RPCs and the least role each needs. Ownership (a submitter cancelling someone
// else's job) is checked by the handler, which knows the job.
enum class Rpc {
  kSubmitJob, kSubmitSweep, kGetJob, kListJobs, kGetSweep, kListSweeps, kWatchJob,
  kCancelJob, kCancelSweep, kGetResults, kFitAlpha, kWhoAmI, kDeleteJob,
  kImportDataset, kGetDataset, kListDatasets,
  kPutEmulator, kGetEmulator, kListEmulators,
  kListJobFiles, kGetJobFile,
};
Role required_role(Rpc rpc);
const char* rpc_name(Rpc rpc);

// Token text: "dem_<id>_<64 hex digits>". The id finds the row; the secret is checked
// against the stored hash in constant time.
struct ParsedToken {
  int64_t id = 0;
  std::string secret;
};
std::optional<ParsedToken> parse_token(std::string_view token);
std::string format_token(int64_t id, std::string_view secret);

// Hex of `bytes` random bytes from /dev/urandom (throws std::runtime_error if unreadable).
std::string random_hex(size_t bytes);
// The stored form: sha256_hex(salt + ":" + secret).
std::string token_hash(std::string_view salt, std::string_view secret);

}  // namespace dem::server
