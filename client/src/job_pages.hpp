#pragma once
// ListJobs page after page: one definition of the paging every command that needs all of
// a sweep's or a tag's jobs uses.
#include <grpcpp/grpcpp.h>

#include <cstddef>
#include <functional>
#include <limits>
#include <memory>
#include <vector>

#include "dem/v1/service.grpc.pb.h"

namespace dem::client {

using ContextFactory = std::function<std::unique_ptr<grpc::ClientContext>()>;

// Appends to `out` every job `request` selects (newest first, as the server pages them),
// stopping once `out` holds at least `limit`. Returns the first failed page's status.
grpc::Status list_all_jobs(v1::DemService::Stub& stub, const ContextFactory& context, v1::ListJobsRequest request,
                           std::vector<v1::Job>& out, std::size_t limit = std::numeric_limits<std::size_t>::max());

}  // namespace dem::client
