// demctl against a hostile server: an in-process gRPC service that lies in its answers
// (demctl trusts no server more than the server trusts a client).
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>

#include "dem/v1/service.grpc.pb.h"
#include "test_support.hpp"

namespace dem::test {
namespace {

// Lists one file of 10 bytes, then streams 3 MiB of it.
class OversizeFileService final : public v1::DemService::Service {
 public:
  grpc::Status ListJobFiles(grpc::ServerContext*, const v1::ListJobFilesRequest*,
                            v1::ListJobFilesResponse* out) override {
    auto* f = out->add_files();
    f->set_name("snap-000.vtp");
    f->set_size(10);
    out->set_total_bytes(10);
    return grpc::Status::OK;
  }
  grpc::Status GetJobFile(grpc::ServerContext* ctx, const v1::GetJobFileRequest* req,
                          grpc::ServerWriter<v1::FileChunk>* writer) override {
    const std::string mib(1 << 20, 'x');
    int64_t at = req->offset();
    for (int k = 0; k < 3 && !ctx->IsCancelled(); ++k) {
      v1::FileChunk c;
      c.set_offset(at);
      c.set_data(mib);
      if (!writer->Write(c)) break;
      at += static_cast<int64_t>(mib.size());
    }
    return grpc::Status::OK;
  }
};

TEST(HostileServer, AFileLargerThanItsListingIsStoppedAndNotKept) {
  TempDir dir;
  OversizeFileService service;
  int port = 0;
  grpc::ServerBuilder b;
  b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  b.RegisterService(&service);
  auto server = b.BuildAndStart();
  ASSERT_NE(port, 0);
  const std::string out = dir.file("snaps");
  const auto run = run_command("DEM_SERVER=127.0.0.1:" + std::to_string(port) + " " + DEMCTL_PATH + " files 1 --out " +
                                   out,
                               dir.file("err.txt"));
  server->Shutdown();
  EXPECT_EQ(run.code, 1) << run.err;
  EXPECT_NE(run.err.find("more than the 10 bytes it listed"), std::string::npos) << run.err;
  std::error_code ec;
  const auto size = std::filesystem::file_size(out + "/snap-000.vtp", ec);
  EXPECT_TRUE(ec || size == 0) << size << " bytes kept";
}

}  // namespace
}  // namespace dem::test
