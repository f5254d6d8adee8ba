#pragma once
// The loop's Simulator backed by the DEM through demd: every batch the loop asks for
// becomes one explicit sweep per experiment (its points x its replicate seeds), run by
// the server's workers on the shared core and stored in the lab's database. A (spec,
// seed) the database already holds is answered from it without running (demd's cache by
// spec hash and code version), and counted as reused, not as a simulation.
#include <grpcpp/grpcpp.h>

#include <functional>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "dem/loop/simulator.hpp"
#include "dem/v1/service.grpc.pb.h"

namespace dem::client {

struct ServerSimulatorOptions {
  std::string server;   // for describe()
  std::string preset = "quick";
  std::string owner;
  std::string tag;      // every job's tag, e.g. "loop potato"; the stage is appended
  int priority = 0;
  double poll_s = 1.0;
  // How long a server that went away (a restart, a dropped connection) is waited for
  // while following a batch: its jobs are stored, so the batch goes on when it is back.
  double reconnect_s = 900;  // as kReconnectS of session.hpp
  std::ostream* progress = nullptr;  // one line per change of the done count
};

class ServerSimulator final : public loop::Simulator {
 public:
  // A fresh context per call; `deadline` false for calls that may wait.
  using ContextFactory = std::function<std::unique_ptr<grpc::ClientContext>()>;
  ServerSimulator(v1::DemService::Stub& stub, ContextFactory context, ServerSimulatorOptions options);

  std::string name() const override;
  Result<std::vector<loop::SimOutcome>> evaluate(const loop::SimRequest& request) override;
  loop::SimCost cost() const override { return cost_; }
  nlohmann::json describe() const override;
  std::vector<std::string> warnings() const override { return warnings_; }

  const std::vector<int64_t>& sweep_ids() const { return sweep_ids_; }

 private:
  struct Submitted {
    int64_t sweep_id = 0;
    std::vector<size_t> point_of_job;  // in job_ids order
    std::vector<int64_t> job_ids;
    std::vector<bool> cached;
    std::string experiment;
  };
  Result<Submitted> submit(const loop::SimRequest& request, const std::vector<size_t>& points,
                           loop::Experiment experiment, uint64_t first_seed, int replicates);
  // As submit, but a point the server refuses (INVALID_ARGUMENT: e.g. too many particles
  // at that point) is submitted alone and left out with a warning instead of failing all.
  Status submit_all(const loop::SimRequest& request, const std::vector<size_t>& points, loop::Experiment experiment,
                    uint64_t first_seed, int replicates, std::vector<Submitted>& out);
  Status wait(const std::vector<Submitted>& sweeps, const std::string& stage);

  v1::DemService::Stub& stub_;
  ContextFactory context_;
  ServerSimulatorOptions opt_;
  loop::SimCost cost_;
  std::vector<int64_t> sweep_ids_;
  std::vector<std::string> warnings_;
  int failed_runs_ = 0;
  std::string code_version_;
  int max_sweep_jobs_ = 1000;
};

// The job kind that runs an experiment.
v1::JobKind kind_of(loop::Experiment experiment);

// Observable names of the loop from a job's result scalars: repose -> repose_angle_deg,
// porosity, bulk_density_kg_m3; short feeder -> alpha_short, feed_rate_g_s; long feeder
// -> alpha_long, feed_rate_g_s. Non-finite values are left out.
std::map<std::string, double> loop_observables(loop::Experiment experiment, const v1::JobResult& result);

}  // namespace dem::client
