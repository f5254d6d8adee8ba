#pragma once
// Shared helpers of the service tests: a temporary directory, an in-test server over
// loopback, polling with a deadline, and a demd_fake subprocess.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "dem/server/params_text.hpp"
#include "dem/server/server.hpp"
#include "dem/v1/service.grpc.pb.h"
#include "fake_executor.hpp"

namespace dem::test {

class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / ("demsvc-" + std::to_string(rd()) + std::to_string(getpid()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

// Polls `done` every 20 ms until it holds or `timeout` passes.
inline bool wait_until(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return done();
}

inline std::unique_ptr<v1::DemService::Stub> make_stub(const std::string& addr) {
  return v1::DemService::NewStub(grpc::CreateChannel(addr, grpc::InsecureChannelCredentials()));
}

inline v1::Job get_job(v1::DemService::Stub& stub, int64_t id) {
  grpc::ClientContext ctx;
  v1::GetJobRequest req;
  req.set_id(id);
  v1::Job job;
  EXPECT_TRUE(stub.GetJob(&ctx, req, &job).ok());
  return job;
}

inline v1::Sweep get_sweep(v1::DemService::Stub& stub, int64_t id) {
  grpc::ClientContext ctx;
  v1::GetSweepRequest req;
  req.set_id(id);
  v1::Sweep s;
  EXPECT_TRUE(stub.GetSweep(&ctx, req, &s).ok());
  return s;
}

inline v1::JobSpec spec(v1::JobKind kind, double sim_time) {
  v1::JobSpec s;
  s.set_kind(kind);
  s.set_preset("test");
  s.mutable_params()->set_sim_time(sim_time);
  return s;
}

// A demd_fake child process with its stderr in a file.
class DemdProcess {
 public:
  DemdProcess(const std::string& binary, const std::vector<std::string>& args, const std::string& log_path)
      : log_path_(log_path) {
    pid_ = fork();
    if (pid_ == 0) {
      FILE* log = std::fopen(log_path.c_str(), "a");
      if (log != nullptr) dup2(fileno(log), STDERR_FILENO);
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(binary.c_str()));
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(binary.c_str(), argv.data());
      _exit(127);
    }
  }
  ~DemdProcess() {
    if (pid_ > 0 && !exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  // The port from the "listening on ... (port N)" log line; 0 if it did not start.
  int wait_for_port(std::chrono::milliseconds timeout, size_t skip_lines_before = 0) {
    int port = 0;
    wait_until(
        [&] {
          std::ifstream in(log_path_);
          std::string line;
          static const std::regex re(R"(\(port (\d+)\))");
          size_t n = 0;
          while (std::getline(in, line)) {
            std::smatch m;
            if (n++ >= skip_lines_before && std::regex_search(line, m, re)) port = std::stoi(m[1]);
          }
          return port != 0;
        },
        timeout);
    return port;
  }
  void signal(int sig) { kill(pid_, sig); }
  // Exit status, or -1 if it did not exit in time.
  int wait_exit(std::chrono::milliseconds timeout) {
    int status = 0;
    const bool done = wait_until([&] { return waitpid(pid_, &status, WNOHANG) == pid_; }, timeout);
    if (!done) return -1;
    exited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  void kill9() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    exited_ = true;
  }

 private:
  std::string log_path_;
  pid_t pid_ = -1;
  bool exited_ = false;
};

inline size_t count_lines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) ++n;
  return n;
}

inline std::string read_all(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A shell command's exit code, stdout and stderr (stderr through the file err_path).
struct CommandRun {
  int code = -1;
  std::string out, err;
};
// Runs `shell_line` through the shell; its stdout in `out`, its exit status in `code`
// (-1 if it did not exit normally or could not be started).
inline CommandRun run_shell_line(const std::string& shell_line) {
  CommandRun r;
  FILE* p = popen(shell_line.c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  size_t n = 0;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// Runs `command`; stderr goes to the file `err_path` and is returned in `err`.
inline CommandRun run_command(const std::string& command, const std::string& err_path) {
  CommandRun r = run_shell_line(command + " 2>" + err_path);
  r.err = read_all(err_path);
  return r;
}

// Runs `command` with its stderr merged into `out`.
inline CommandRun run_command_merged(const std::string& command) { return run_shell_line(command + " 2>&1"); }

}  // namespace dem::test
