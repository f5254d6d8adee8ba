#include "job_common.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "dem/io.hpp"

namespace dem::jobs::detail {
namespace {

constexpr char kMagic[8] = {'D', 'E', 'M', 'J', 'O', 'B', '1', '\n'};
// Progress is cheap to produce but the wall clock is not free: read it every few steps.
constexpr std::int64_t kClockEvery = 32;

Error io_error(const std::string& message) { return Error{Error::Code::kIo, "checkpoint_path", message}; }

}  // namespace

Status write_job_checkpoint(const std::string& path, const nlohmann::json& job_state, const System& sys) {
  const std::string sys_path = path + ".system";
  if (Status s = sys.save_checkpoint(sys_path); !s.ok()) return s;
  std::string sys_bytes;
  {
    std::ifstream in(sys_path, std::ios::binary);
    if (!in) return io_error("cannot read back " + sys_path);
    sys_bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const std::string state = job_state.dump();
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return io_error("cannot write checkpoint file " + tmp);
    out.write(kMagic, sizeof(kMagic));
    const std::uint64_t n = state.size();
    out.write(reinterpret_cast<const char*>(&n), sizeof(n));
    out.write(state.data(), std::streamsize(state.size()));
    out.write(sys_bytes.data(), std::streamsize(sys_bytes.size()));
    out.flush();
    if (!out) return io_error("failed writing checkpoint file " + tmp);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return io_error("cannot rename " + tmp + " to " + path + ": " + ec.message());
  std::filesystem::remove(sys_path, ec);
  return Status::Ok();
}

Result<nlohmann::json> read_job_checkpoint(const std::string& path, System& sys, const std::string& spec_hash) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return io_error("cannot open checkpoint file " + path);
  char magic[8];
  if (!in.read(magic, 8) || std::memcmp(magic, kMagic, 8) != 0)
    return io_error("checkpoint " + path + " is not a job checkpoint");
  std::uint64_t n = 0;
  constexpr std::uint64_t kMaxState = std::uint64_t(1) << 32;
  if (!in.read(reinterpret_cast<char*>(&n), sizeof(n)) || n > kMaxState)
    return io_error("checkpoint " + path + " is truncated");
  std::string state(n, '\0');
  if (!in.read(state.data(), std::streamsize(n))) return io_error("checkpoint " + path + " is truncated");
  // The job state says which spec wrote it: refuse another spec's checkpoint before
  // touching the system.
  nlohmann::json j = nlohmann::json::parse(state, nullptr, false);
  if (j.is_discarded()) return io_error("checkpoint " + path + " has a damaged job state");
  if (!j.contains("spec_hash") || !j["spec_hash"].is_string() || j["spec_hash"].get<std::string>() != spec_hash)
    return Error{Error::Code::kFailedPrecondition, "checkpoint_path",
                 "checkpoint " + path + " belongs to a different spec"};
  const std::string sys_path = path + ".system-load";
  {
    std::ofstream out(sys_path, std::ios::binary | std::ios::trunc);
    if (!out) return io_error("cannot write " + sys_path);
    out << in.rdbuf();
    if (!out) return io_error("cannot copy the system state of " + path);
  }
  const Status loaded = sys.load_checkpoint(sys_path);
  std::error_code ec;
  std::filesystem::remove(sys_path, ec);
  if (!loaded.ok()) return loaded.error();
  return j;
}

StepGuard::StepGuard(const RunControl& control, double sim_time_end, double wall_before)
    : control_(control),
      sim_end_(sim_time_end),
      wall_before_(wall_before),
      snapshots_(control.vtk_dir, control.vtk_every_s, control.vtk_every) {
  start_ = last_progress_ = last_checkpoint_ = Clock::now();
}

double StepGuard::wall_seconds() const {
  return std::chrono::duration<double>(Clock::now() - start_).count();
}

void StepGuard::report(const System& sys) {
  if (sim_start_ < 0) sim_start_ = sys.time();
  if (!control_.on_progress) return;
  Progress p;
  p.sim_time = sys.time();
  p.sim_time_end = sim_end_;
  p.fraction = sim_end_ > 0 ? std::clamp(sys.time() / sim_end_, 0.0, 1.0) : 0.0;
  p.particles = std::int64_t(sys.live_particles());
  p.wall_seconds = wall_seconds();
  const double done = sys.time() - sim_start_;
  if (done > 0 && p.wall_seconds > 1.0) p.eta_seconds = std::max(0.0, (sim_end_ - sys.time()) / done * p.wall_seconds);
  p.phase = phase_;
  control_.on_progress(p);
}

Status StepGuard::after_step(const System& sys, const std::function<Status()>& save) {
  if (sim_start_ < 0) sim_start_ = sys.time();
  if (Status s = snapshots_.after_step(sys); !s.ok()) return s;
  if (control_.cancel && control_.cancel->load(std::memory_order_relaxed)) {
    report(sys);
    if (!control_.checkpoint_path.empty())
      if (Status s = save(); !s.ok()) return s;
    return Error{Error::Code::kCancelled, "", "cancelled at t = " + std::to_string(sys.time()) + " s" +
                                                  (control_.checkpoint_path.empty() ? "" : " (checkpoint written)")};
  }
  if (++counter_ % kClockEvery != 0) return Status::Ok();
  const auto now = Clock::now();
  if (std::chrono::duration<double>(now - last_progress_).count() >= control_.progress_interval_s) {
    last_progress_ = now;
    report(sys);
  }
  if (!control_.checkpoint_path.empty() &&
      std::chrono::duration<double>(now - last_checkpoint_).count() >= control_.checkpoint_interval_s) {
    if (Status s = save(); !s.ok()) return s;
    last_checkpoint_ = Clock::now();
  }
  return Status::Ok();
}

void add_scalar(v1::JobResult& r, const std::string& name, double value, const std::string& unit) {
  auto* s = r.add_scalars();
  s->set_name(name);
  s->set_value(value);
  s->set_unit(unit);
}

void add_series(v1::JobResult& r, const std::string& name, const std::vector<std::string>& columns,
                const std::vector<double>& row_major) {
  auto* s = r.add_series();
  s->set_name(name);
  for (const auto& c : columns) s->add_columns(c);
  for (double v : row_major) s->add_values(v);
}

}  // namespace dem::jobs::detail
