#include "files_command.hpp"
#include "session.hpp"

#include <filesystem>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

namespace dem::client {
namespace {


std::string megabytes(int64_t bytes) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f MB", double(bytes) / 1e6);
  return buf;
}

// Appends the file's bytes past `have` to `path`; the size it ends at, or -1 (printed).
int64_t fetch_rest(Connection& c, int64_t job_id, const v1::JobFile& file, const std::string& path, int64_t have) {
  v1::GetJobFileRequest req;
  req.set_job_id(job_id);
  req.set_name(file.name());
  req.set_offset(have);
  auto ctx = c.context(false);  // no deadline: a large file takes as long as it takes
  auto reader = c.stub.GetJobFile(ctx.get(), req);
  std::ofstream out(path, std::ios::binary | std::ios::app);
  if (!out) {
    std::cerr << "demctl: cannot write " << path << "\n";
    return -1;
  }
  v1::FileChunk chunk;
  int64_t at = have;
  // No more than the listing said (the index and the series, rewritten while a job runs,
  // may have grown since: a margin for them): a server cannot fill the disk.
  const bool rewritten = file.name() == "snapshots.pvd" || file.name() == "snapshots.index";
  const int64_t most = file.size() + (rewritten ? int64_t{16} << 20 : 0);
  while (reader->Read(&chunk)) {
    if (chunk.offset() != at) {
      std::cerr << "demctl: " << file.name() << ": the server sent bytes from " << chunk.offset() << ", expected "
                << at << "\n";
      return -1;
    }
    if (at + int64_t(chunk.data().size()) > most) {
      ctx->TryCancel();
      (void)reader->Finish();  // CANCELLED: the call ends here
      out.close();
      std::error_code ec;
      std::filesystem::resize_file(path, std::uintmax_t(have), ec);  // what it held before
      std::cerr << "demctl: " << file.name() << ": the server sends more than the " << file.size()
                << " bytes it listed; stopped, nothing of it kept\n";
      return -1;
    }
    out.write(chunk.data().data(), std::streamsize(chunk.data().size()));
    at += int64_t(chunk.data().size());
  }
  out.close();
  const grpc::Status st = reader->Finish();
  if (!st.ok()) {
    c.report(st);
    return -1;
  }
  if (!out) {
    std::cerr << "demctl: failed writing " << path << "\n";
    return -1;
  }
  return at;
}

}  // namespace

int files_command(Connection& c, const FilesOptions& o) {
  v1::ListJobFilesRequest req;
  req.set_job_id(o.job_id);
  v1::ListJobFilesResponse list;
  {
    auto ctx = c.context(true);
    const grpc::Status st = c.stub.ListJobFiles(ctx.get(), req, &list);
    if (!st.ok()) return c.report(st);
  }
  const bool running = list.state() == v1::JOB_STATE_QUEUED || list.state() == v1::JOB_STATE_RUNNING;
  if (o.list_only) {
    if (c.format == Format::kJson) {
      nlohmann::json files = nlohmann::json::array();
      for (const auto& f : list.files()) files.push_back({{"name", f.name()}, {"size", f.size()}});
      std::cout << nlohmann::json{{"job_id", o.job_id},
                                  {"state", v1::JobState_Name(list.state())},
                                  {"total_bytes", list.total_bytes()},
                                  {"files", files}}
                       .dump(2)
                << "\n";
    } else {
      for (const auto& f : list.files()) std::cout << f.size() << "\t" << f.name() << "\n";
      std::cerr << "demctl: job " << o.job_id << ": " << list.files_size() << " files, "
                << megabytes(list.total_bytes()) << (running ? " so far (the job is still running)" : "") << "\n";
    }
    return kExitOk;
  }
  if (list.files_size() == 0) {
    std::cerr << "demctl: job " << o.job_id << " has no files"
              << (running ? " yet" : " (submit it with --snapshots SECONDS to get particle snapshots)") << "\n";
    return running ? kExitOk : kExitJobFailed;
  }
  const std::string dir = o.out_dir.empty() ? "job-" + std::to_string(o.job_id) : o.out_dir;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    std::cerr << "demctl: cannot create " << dir << ": " << ec.message() << "\n";
    return kExitJobFailed;
  }
  int64_t fetched = 0, kept = 0;
  int n = 0;
  for (const auto& f : list.files()) {
    ++n;
    // A name is a plain file name: a server cannot make us write outside the folder.
    if (f.name().empty() || f.name().find('/') != std::string::npos || f.name().front() == '.') {
      std::cerr << "demctl: the server listed a file named \"" << f.name().substr(0, 80)
                << "\", not a plain file name; stopped\n";
      return kExitJobFailed;
    }
    const std::string path = (std::filesystem::path(dir) / f.name()).string();
    int64_t have = std::filesystem::exists(path, ec) ? int64_t(std::filesystem::file_size(path, ec)) : 0;
    // The index and the series are rewritten as snapshots come: always fetched whole.
    const bool rewritten = f.name() == "snapshots.pvd" || f.name() == "snapshots.index";
    if (have > f.size() || rewritten) {
      std::filesystem::remove(path, ec);
      have = 0;
    }
    if (have == f.size()) {
      kept += have;
      continue;
    }
    const int64_t end = fetch_rest(c, o.job_id, f, path, have);
    if (end < 0) {
      std::cerr << "demctl: stopped at " << f.name() << " (" << n << " of " << list.files_size()
                << "); run the same command again to resume\n";
      return kExitJobFailed;
    }
    if (end != f.size()) {
      std::cerr << "demctl: " << f.name() << " has " << end << " bytes, the server listed " << f.size() << "\n";
      return kExitJobFailed;
    }
    fetched += end - have;
    std::cerr << "\rdemctl: " << n << "/" << list.files_size() << " files, " << megabytes(fetched) << " fetched"
              << std::flush;
  }
  std::cerr << "\rdemctl: job " << o.job_id << ": " << list.files_size() << " files in " << dir << " ("
            << megabytes(fetched) << " fetched, " << megabytes(kept) << " already there)"
            << (running ? "; the job is still running: run again for the rest" : "")
            << "\n       open " << (std::filesystem::path(dir) / "snapshots.pvd").string()
            << " in ParaView (glyph the particles by radius to see spheres)\n";
  return kExitOk;
}

}  // namespace dem::client
