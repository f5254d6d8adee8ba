#include "dem/server/auth.hpp"

#include <charconv>
#include <fstream>
#include <stdexcept>

#include "sha256.hpp"

namespace dem::server {

std::string role_name(Role role) {
  switch (role) {
    case Role::kReader: return "reader";
    case Role::kSubmitter: return "submitter";
    case Role::kAdmin: return "admin";
  }
  return "reader";
}

std::optional<Role> parse_role(std::string_view text) {
  if (text == "reader") return Role::kReader;
  if (text == "submitter") return Role::kSubmitter;
  if (text == "admin") return Role::kAdmin;
  return std::nullopt;
}

Role required_role(Rpc rpc) {
  switch (rpc) {
    case Rpc::kSubmitJob:
    case Rpc::kSubmitSweep:
    case Rpc::kCancelJob:
    case Rpc::kCancelSweep:
    case Rpc::kImportDataset:
    case Rpc::kPutEmulator: return Role::kSubmitter;
    case Rpc::kDeleteJob: return Role::kAdmin;
    case Rpc::kGetJob:
    case Rpc::kListJobs:
    case Rpc::kGetSweep:
    case Rpc::kListSweeps:
    case Rpc::kWatchJob:
    case Rpc::kGetResults:
    case Rpc::kFitAlpha:
    case Rpc::kWhoAmI:
    case Rpc::kGetDataset:
    case Rpc::kListDatasets:
    case Rpc::kGetEmulator:
    case Rpc::kListEmulators:
    case Rpc::kListJobFiles:
    case Rpc::kGetJobFile: return Role::kReader;
  }
  return Role::kAdmin;
}

const char* rpc_name(Rpc rpc) {
  switch (rpc) {
    case Rpc::kSubmitJob: return "SubmitJob";
    case Rpc::kSubmitSweep: return "SubmitSweep";
    case Rpc::kGetJob: return "GetJob";
    case Rpc::kListJobs: return "ListJobs";
    case Rpc::kGetSweep: return "GetSweep";
    case Rpc::kListSweeps: return "ListSweeps";
    case Rpc::kWatchJob: return "WatchJob";
    case Rpc::kCancelJob: return "CancelJob";
    case Rpc::kCancelSweep: return "CancelSweep";
    case Rpc::kGetResults: return "GetResults";
    case Rpc::kFitAlpha: return "FitAlpha";
    case Rpc::kWhoAmI: return "WhoAmI";
    case Rpc::kDeleteJob: return "DeleteJob";
    case Rpc::kImportDataset: return "ImportDataset";
    case Rpc::kGetDataset: return "GetDataset";
    case Rpc::kListDatasets: return "ListDatasets";
    case Rpc::kPutEmulator: return "PutEmulator";
    case Rpc::kGetEmulator: return "GetEmulator";
    case Rpc::kListEmulators: return "ListEmulators";
    case Rpc::kListJobFiles: return "ListJobFiles";
    case Rpc::kGetJobFile: return "GetJobFile";
  }
  return "?";
}

std::optional<ParsedToken> parse_token(std::string_view token) {
  constexpr std::string_view kPrefix = "dem_";
  if (token.substr(0, kPrefix.size()) != kPrefix) return std::nullopt;
  token.remove_prefix(kPrefix.size());
  const auto us = token.find('_');
  if (us == std::string_view::npos || us == 0 || us > 18) return std::nullopt;
  ParsedToken p;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + us, p.id);
  if (ec != std::errc() || end != token.data() + us || p.id <= 0) return std::nullopt;
  const auto secret = token.substr(us + 1);
  if (secret.size() != 64) return std::nullopt;
  for (char c : secret)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return std::nullopt;
  p.secret = std::string(secret);
  return p;
}

std::string format_token(int64_t id, std::string_view secret) {
  return "dem_" + std::to_string(id) + "_" + std::string(secret);
}

std::string random_hex(size_t bytes) {
  std::ifstream in("/dev/urandom", std::ios::binary);
  std::string raw(bytes, '\0');
  if (!in.read(raw.data(), static_cast<std::streamsize>(bytes))) throw std::runtime_error("cannot read /dev/urandom");
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (unsigned char c : raw) {
    out.push_back(kHex[c >> 4]);
    out.push_back(kHex[c & 15]);
  }
  return out;
}

std::string token_hash(std::string_view salt, std::string_view secret) {
  std::string input(salt);
  input += ':';
  input += secret;
  return sha256_hex(input);
}

}  // namespace dem::server
