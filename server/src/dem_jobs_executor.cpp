// The production binding: compiled only when the dem_jobs target exists.
#include "dem/server/job_executor.hpp"

namespace dem::server {
namespace {

class DemJobsExecutor final : public JobExecutor {
 public:
  Result<v1::JobSpec> resolve(const v1::JobSpec& spec) override { return jobs::resolve_spec(spec); }
  Result<v1::JobResult> run(const v1::JobSpec& resolved, const jobs::RunControl& control) override {
    return jobs::run_job(resolved, control);
  }
  Result<jobs::CostEstimate> estimate_cost(const v1::JobSpec& resolved) override {
    return jobs::estimate_cost(resolved);
  }
  std::string spec_hash(const v1::JobSpec& resolved) override { return jobs::spec_hash(resolved); }
  std::string code_version() override { return jobs::code_version(); }
  std::string physics_version() override { return jobs::physics_version(); }
};

}  // namespace

std::unique_ptr<JobExecutor> make_default_executor() { return std::make_unique<DemJobsExecutor>(); }
bool default_executor_is_real() { return true; }

}  // namespace dem::server
