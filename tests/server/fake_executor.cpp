#include "fake_executor.hpp"

#include <algorithm>

#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <fstream>
#include <functional>
#include <stdexcept>
#include <thread>

namespace dem::test {
namespace {

constexpr double kDefaultSimTime = 0.3;        // s; short enough for unit tests
constexpr int64_t kDefaultParticles = 1000;
constexpr double kDefaultRps = 0.8;            // the seed's model speed
constexpr double kMaxRps = 5.0;
constexpr auto kStep = std::chrono::milliseconds(10);

std::string canonical(const v1::JobSpec& spec) {
  v1::JobSpec copy = spec;
  copy.clear_tag();  // not part of the hash, as in dem::jobs
  std::string out;
  google::protobuf::util::JsonPrintOptions opt;
  opt.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(copy, &out, opt);
  return out;
}

double read_checkpoint(const std::string& path) {
  if (path.empty()) return -1;
  std::ifstream in(path);
  double done = -1;
  if (in >> done) return done;
  return -1;
}

void write_checkpoint(const std::string& path, double done) {
  if (path.empty()) return;
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << done << "\n";
  }
  std::rename(tmp.c_str(), path.c_str());
}

}  // namespace

Result<v1::JobSpec> FakeExecutor::resolve(const v1::JobSpec& spec) {
  if (spec.kind() != v1::REPOSE && spec.kind() != v1::SHORT_FEEDER && spec.kind() != v1::LONG_FEEDER)
    return invalid_argument("kind", "unknown job kind");
  v1::JobSpec r = spec;
  if (r.preset().empty()) r.set_preset("quick");
  if (r.preset() != "quick" && r.preset() != "test" && r.preset() != "paper")
    return invalid_argument("preset", "unknown preset \"" + r.preset() + "\" (paper, quick, test)");
  auto* p = r.mutable_params();
  if (!p->has_sim_time()) p->set_sim_time(kDefaultSimTime);
  if (p->sim_time() <= 0 || p->sim_time() > 600) return invalid_argument("params.sim_time", "must be in (0, 600] s");
  if (r.kind() == v1::REPOSE) {
    if (!p->has_max_particles()) p->set_max_particles(kDefaultParticles);
    if (p->max_particles() <= 0) return invalid_argument("params.max_particles", "must be positive");
  } else {
    if (!p->has_rps()) p->set_rps(kDefaultRps);
    if (p->rps() <= 0 || p->rps() > kMaxRps) return invalid_argument("params.rps", "must be in (0, 5] rev/s");
  }
  if (!p->has_adhesion_force()) p->set_adhesion_force(0);
  if (p->adhesion_force() < 0) return invalid_argument("params.adhesion_force", "must be >= 0 N");
  return r;
}

Result<jobs::CostEstimate> FakeExecutor::estimate_cost(const v1::JobSpec& resolved) {
  const auto& p = resolved.params();
  jobs::CostEstimate c;
  c.particles = 1000;
  if (resolved.kind() != v1::REPOSE && p.has_particle_diameter()) {
    // A feeder's barrel annulus and hopper at random close packing, as the real estimate.
    const double d = p.particle_diameter(), pi = 3.14159265358979;
    const double annulus = 0.25 * pi * (p.barrel_diameter() * p.barrel_diameter() - p.shaft_diameter() * p.shaft_diameter());
    const double volume = annulus * (p.hopper_length() + p.feeder_length()) +
                          p.hopper_length() * p.hopper_width() * (p.hopper_height() + p.barrel_diameter());
    c.particles = std::max(c.particles, 0.64 * volume / (pi / 6 * d * d * d));
  }
  const double dt_fraction = p.has_dt_fraction() ? p.dt_fraction() : 0.06;
  if (!(dt_fraction > 0)) return invalid_argument("params.dt_fraction", "must be > 0");
  c.steps = 1000 * p.sim_time() * 0.06 / dt_fraction;
  c.particle_steps = c.particles * c.steps;
  return c;
}

std::string FakeExecutor::spec_hash(const v1::JobSpec& resolved) {
  return std::to_string(std::hash<std::string>{}(canonical(resolved)));
}

Result<v1::JobResult> FakeExecutor::run(const v1::JobSpec& spec, const jobs::RunControl& control) {
  ++runs_started;
  const auto& p = spec.params();
  if (p.friction_pp() == 0.99) throw std::runtime_error("fake executor asked to throw");
  const double total = p.sim_time();
  double done = read_checkpoint(control.checkpoint_path);
  const bool resumed = done >= 0;
  if (resumed) {
    ++runs_resumed;
  } else {
    done = 0;
  }
  const auto started = std::chrono::steady_clock::now();
  auto last_progress = started - std::chrono::hours(1);
  const double dt = std::chrono::duration<double>(kStep).count() / wall_per_sim_second_;
  while (done < total) {
    if (control.cancel != nullptr && control.cancel->load()) {
      write_checkpoint(control.checkpoint_path, done);
      return Error{Error::Code::kCancelled, "", "cancelled"};
    }
    std::this_thread::sleep_for(kStep);
    done = std::min(total, done + dt);
    const auto now = std::chrono::steady_clock::now();
    if (control.on_progress &&
        std::chrono::duration<double>(now - last_progress).count() >= control.progress_interval_s) {
      last_progress = now;
      jobs::Progress pr;
      pr.fraction = done / total;
      pr.sim_time = done;
      pr.sim_time_end = total;
      pr.particles = 100;
      pr.wall_seconds = std::chrono::duration<double>(now - started).count();
      pr.eta_seconds = (total - done) * wall_per_sim_second_;
      pr.phase = "steady";
      control.on_progress(pr);
    }
    write_checkpoint(control.checkpoint_path, done);
  }
  if (p.restitution() == 1.0)
    return Error{Error::Code::kNumericalFailure, "", "particles left the domain: the run became unstable"};

  v1::JobResult result;
  result.set_kind(spec.kind());
  auto add = [&](const char* name, double value, const char* unit) {
    auto* s = result.add_scalars();
    s->set_name(name);
    s->set_value(value);
    s->set_unit(unit);
  };
  if (spec.kind() == v1::REPOSE) {
    add("repose_angle_deg", 35.0 + 6e6 * p.adhesion_force() + 0.01 * static_cast<double>(spec.seed() % 7), "deg");
    add("porosity", 0.45 + 1e4 * p.adhesion_force(), "");
  } else {
    const double alpha = expected_alpha(p.adhesion_force());
    const double x = alpha * p.rps() * (1.0 + p.rolling_friction() * p.rps());
    add("feed_rate_g_s", x, "g/s");
    add("alpha_g_per_rev", x / p.rps(), "g/rev");
    auto* s = result.add_series();
    s->set_name("discharged_mass");
    s->add_columns("time_s");
    s->add_columns("mass_g");
    for (int i = 0; i <= 4; ++i) {
      s->add_values(i * 0.25 * total);
      s->add_values(x * i * 0.25 * total);
    }
  }
  auto* pv = result.mutable_provenance();
  pv->set_spec_json(canonical(spec));
  pv->set_spec_hash(spec_hash(spec));
  pv->set_code_version(code_version());
  pv->set_physics_version(physics_version());
  pv->set_seed(spec.seed());
  pv->set_preset(spec.preset());
  pv->set_host("test");
  pv->set_wall_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
  pv->set_threads(control.threads);
  pv->set_particle_steps(1e6 * total);  // for the per-user budget tests
  pv->set_steps(static_cast<int64_t>(1000 * total));
  pv->set_sim_time(total);
  pv->set_resumed(resumed);
  pv->add_notes("fake executor");
  return result;
}

}  // namespace dem::test
