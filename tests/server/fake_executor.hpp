#pragma once
// A stand-in for dem::jobs in service tests: takes real wall time (sim_time seconds times
// a scale), reports progress, honours cancel, writes and resumes from a checkpoint file,
// and returns results shaped like the real jobs'. Feed rate follows X = alpha * N with
// alpha = 2 g/rev - 1e5 * adhesion_force, so a sweep's alpha fit has a known answer;
// rolling_friction adds a quadratic term (a deliberate deviation from linearity).
// Triggers for failure paths: restitution == 1 fails with an instability message,
// friction_pp == 0.99 throws.
#include <atomic>

#include "dem/server/job_executor.hpp"

namespace dem::test {

class FakeExecutor final : public server::JobExecutor {
 public:
  explicit FakeExecutor(double wall_per_sim_second = 1.0) : wall_per_sim_second_(wall_per_sim_second) {}

  Result<v1::JobSpec> resolve(const v1::JobSpec& spec) override;
  Result<v1::JobResult> run(const v1::JobSpec& resolved, const jobs::RunControl& control) override;
  // 1000 particles; 1000 steps per simulated second at dt_fraction 0.06 (fewer steps at a
  // larger dt_fraction), so the default estimate is what run() charges: 1e6 x sim_time.
  Result<jobs::CostEstimate> estimate_cost(const v1::JobSpec& resolved) override;
  std::string spec_hash(const v1::JobSpec& resolved) override;
  std::string code_version() override { return "fake-1"; }
  std::string physics_version() override { return "fake-physics-1"; }

  static double expected_alpha(double adhesion_force) { return 2.0 - 1e5 * adhesion_force; }

  std::atomic<int> runs_started{0};
  std::atomic<int> runs_resumed{0};

 private:
  double wall_per_sim_second_;
};

}  // namespace dem::test
