#pragma once
// The gRPC surface: validates every request first, then calls the store and the pool.
// Errors travel as dem::Error values and become a grpc::Status only here.
#include <atomic>

#include "dem/server/auth.hpp"
#include "dem/server/job_executor.hpp"
#include "dem/server/job_hub.hpp"
#include "dem/server/server.hpp"
#include "dem/server/store.hpp"
#include "dem/server/worker_pool.hpp"
#include "dem/v1/service.grpc.pb.h"

namespace dem::server {

class DemServiceImpl final : public v1::DemService::CallbackService {
 public:
  DemServiceImpl(const ServerConfig& config, Store& store, WorkerPool& pool, JobHub& hub, JobExecutor& executor)
      : config_(config), store_(store), pool_(pool), hub_(hub), executor_(executor) {}

  // Submissions answer UNAVAILABLE from now on.
  void stop_taking_work() { draining_ = true; }

  grpc::ServerUnaryReactor* SubmitJob(grpc::CallbackServerContext* ctx, const v1::SubmitJobRequest* req,
                                      v1::SubmitJobResponse* resp) override;
  grpc::ServerUnaryReactor* SubmitSweep(grpc::CallbackServerContext* ctx, const v1::SubmitSweepRequest* req,
                                        v1::SubmitSweepResponse* resp) override;
  grpc::ServerUnaryReactor* GetJob(grpc::CallbackServerContext* ctx, const v1::GetJobRequest* req,
                                   v1::Job* resp) override;
  grpc::ServerUnaryReactor* ListJobs(grpc::CallbackServerContext* ctx, const v1::ListJobsRequest* req,
                                     v1::ListJobsResponse* resp) override;
  grpc::ServerUnaryReactor* GetSweep(grpc::CallbackServerContext* ctx, const v1::GetSweepRequest* req,
                                     v1::Sweep* resp) override;
  grpc::ServerUnaryReactor* ListSweeps(grpc::CallbackServerContext* ctx, const v1::ListSweepsRequest* req,
                                       v1::ListSweepsResponse* resp) override;
  grpc::ServerWriteReactor<v1::JobEvent>* WatchJob(grpc::CallbackServerContext* ctx,
                                                   const v1::WatchJobRequest* req) override;
  grpc::ServerUnaryReactor* CancelJob(grpc::CallbackServerContext* ctx, const v1::CancelJobRequest* req,
                                      v1::Job* resp) override;
  grpc::ServerUnaryReactor* CancelSweep(grpc::CallbackServerContext* ctx, const v1::CancelSweepRequest* req,
                                        v1::Sweep* resp) override;
  grpc::ServerUnaryReactor* GetResults(grpc::CallbackServerContext* ctx, const v1::GetResultsRequest* req,
                                       v1::GetResultsResponse* resp) override;
  grpc::ServerUnaryReactor* FitAlpha(grpc::CallbackServerContext* ctx, const v1::FitAlphaRequest* req,
                                     v1::FitAlphaResponse* resp) override;
  grpc::ServerUnaryReactor* WhoAmI(grpc::CallbackServerContext* ctx, const v1::WhoAmIRequest* req,
                                   v1::WhoAmIResponse* resp) override;
  grpc::ServerUnaryReactor* DeleteJob(grpc::CallbackServerContext* ctx, const v1::DeleteJobRequest* req,
                                      v1::DeleteJobResponse* resp) override;
  grpc::ServerUnaryReactor* ImportDataset(grpc::CallbackServerContext* ctx, const v1::ImportDatasetRequest* req,
                                          v1::Dataset* resp) override;
  grpc::ServerUnaryReactor* GetDataset(grpc::CallbackServerContext* ctx, const v1::GetDatasetRequest* req,
                                       v1::Dataset* resp) override;
  grpc::ServerUnaryReactor* ListDatasets(grpc::CallbackServerContext* ctx, const v1::ListDatasetsRequest* req,
                                         v1::ListDatasetsResponse* resp) override;
  grpc::ServerUnaryReactor* PutEmulator(grpc::CallbackServerContext* ctx, const v1::PutEmulatorRequest* req,
                                        v1::Emulator* resp) override;
  grpc::ServerUnaryReactor* GetEmulator(grpc::CallbackServerContext* ctx, const v1::GetEmulatorRequest* req,
                                        v1::Emulator* resp) override;
  grpc::ServerUnaryReactor* ListEmulators(grpc::CallbackServerContext* ctx, const v1::ListEmulatorsRequest* req,
                                          v1::ListEmulatorsResponse* resp) override;
  grpc::ServerUnaryReactor* ListJobFiles(grpc::CallbackServerContext* ctx, const v1::ListJobFilesRequest* req,
                                         v1::ListJobFilesResponse* resp) override;
  grpc::ServerWriteReactor<v1::FileChunk>* GetJobFile(grpc::CallbackServerContext* ctx,
                                                      const v1::GetJobFileRequest* req) override;

  // The handlers' bodies, callable without gRPC (and used by it). `who` is the caller
  // (nullptr: no authentication, the request's owner field is taken as given).
  Status submit_job(const v1::SubmitJobRequest& req, v1::SubmitJobResponse& resp, const Principal* who = nullptr);
  Status submit_sweep(const v1::SubmitSweepRequest& req, v1::SubmitSweepResponse& resp,
                       const Principal* who = nullptr);
  Status fit_alpha(const v1::FitAlphaRequest& req, v1::FitAlphaResponse& resp);
  Status import_dataset(const v1::ImportDatasetRequest& req, v1::Dataset& resp, const Principal* who = nullptr);
  Status put_emulator(const v1::PutEmulatorRequest& req, v1::Emulator& resp, const Principal* who = nullptr);

  // The caller behind a call, or UNAUTHENTICATED / PERMISSION_DENIED for `rpc`. With
  // no_auth every caller is an admin named after the request's owner (or "anonymous").
  Result<Principal> authorize(const grpc::CallbackServerContext* ctx, Rpc rpc);

 private:
  Status check_common(int priority, const std::string& owner, const std::string& tag);
  Status check_priority(int priority, const Principal* who) const;
  // The owner a submission is stored under, or PERMISSION_DENIED.
  Result<std::string> submission_owner(const std::string& requested, const Principal* who);
  SubmitOptions submit_options(int priority, const std::string& owner, bool rerun) const;
  // A submitter may touch only its own jobs; an admin any.
  Status check_owner(const Principal& who, const std::string& owner, const std::string& what);
  Result<NewJob> prepare(const v1::JobSpec& spec, const std::string& field_prefix);

  const ServerConfig& config_;
  Store& store_;
  WorkerPool& pool_;
  JobHub& hub_;
  JobExecutor& executor_;
  std::atomic<bool> draining_{false};
};

grpc::Status to_grpc(const Error& e);

}  // namespace dem::server
