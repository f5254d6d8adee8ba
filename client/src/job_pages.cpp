#include "job_pages.hpp"

namespace dem::client {

grpc::Status list_all_jobs(v1::DemService::Stub& stub, const ContextFactory& context, v1::ListJobsRequest request,
                           std::vector<v1::Job>& out, std::size_t limit) {
  if (request.page_size() == 0) request.set_page_size(1000);  // the server's largest page
  for (;;) {
    v1::ListJobsResponse page;
    auto ctx = context();
    const grpc::Status st = stub.ListJobs(ctx.get(), request, &page);
    if (!st.ok()) return st;
    out.insert(out.end(), page.jobs().begin(), page.jobs().end());
    if (page.next_page_token() == 0 || out.size() >= limit) return grpc::Status::OK;
    request.set_page_token(page.next_page_token());
  }
}

}  // namespace dem::client
