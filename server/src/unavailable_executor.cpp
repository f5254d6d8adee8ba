// Used while the dem_jobs library does not exist: demd starts, serves reads and refuses
// new work with a clear sentence instead of failing to build.
#include "dem/server/job_executor.hpp"

namespace dem::server {
namespace {

class UnavailableExecutor final : public JobExecutor {
 public:
  Result<v1::JobSpec> resolve(const v1::JobSpec&) override {
    return Error{Error::Code::kFailedPrecondition, "kind",
                 "this demd was built without the DEM core (dem_jobs); it cannot run jobs"};
  }
  Result<v1::JobResult> run(const v1::JobSpec&, const jobs::RunControl&) override {
    return Error{Error::Code::kFailedPrecondition, "", "this demd was built without dem_jobs"};
  }
  Result<jobs::CostEstimate> estimate_cost(const v1::JobSpec&) override {
    return Error{Error::Code::kFailedPrecondition, "", "this demd was built without dem_jobs"};
  }
  std::string spec_hash(const v1::JobSpec&) override { return {}; }
  std::string code_version() override { return "none"; }
  std::string physics_version() override { return "none"; }
};

}  // namespace

std::unique_ptr<JobExecutor> make_default_executor() { return std::make_unique<UnavailableExecutor>(); }
bool default_executor_is_real() { return false; }

}  // namespace dem::server
