// The loop's DEM-backed simulator against an in-process demd with the fake executor
// (fast, deterministic results): explicit sweeps, means and standard errors over seeds,
// database reuse counted as such, and single failed or refused runs left out with a
// warning instead of failing the batch.
#include "server_simulator.hpp"

#include <chrono>
#include <cmath>
#include <sstream>
#include <thread>

#include "test_support.hpp"

namespace dem::test {
namespace {

// An in-process demd on a free port of loopback, without TLS or auth.
server::ServerConfig local_config(const std::string& db_path, int workers) {
  server::ServerConfig c;
  c.db_path = db_path;
  c.listen = "127.0.0.1:0";
  c.workers = workers;
  c.progress_interval_s = 0.05;
  c.max_particles = 100000;
  c.plaintext = c.no_auth = true;
  return c;
}

class ServerSimulatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const server::ServerConfig c = local_config(dir_.file("sim.db"), 2);
    auto srv = server::DemServer::start(c, std::make_unique<FakeExecutor>(0.01));
    ASSERT_TRUE(srv.ok()) << srv.error().to_string();
    server_ = std::move(*srv);
    stub_ = make_stub("127.0.0.1:" + std::to_string(server_->port()));
    client::ServerSimulatorOptions o;
    o.preset = "test";
    o.tag = "loop unit";
    o.poll_s = 0.05;
    sim_ = std::make_unique<client::ServerSimulator>(
        *stub_, [] { return std::make_unique<grpc::ClientContext>(); }, o);
  }

  static loop::SimPoint repose(double adhesion) {
    loop::SimPoint p;
    p.experiment = loop::Experiment::kRepose;
    p.params = {{"adhesion_force", adhesion}, {"sim_time", 0.05}};
    return p;
  }

  TempDir dir_;
  std::unique_ptr<server::DemServer> server_;
  std::unique_ptr<v1::DemService::Stub> stub_;
  std::unique_ptr<client::ServerSimulator> sim_;
};

TEST_F(ServerSimulatorTest, MeansOverSeedsReuseAndFailedRunsLeftOut) {
  loop::SimRequest req;
  req.stage = "design";
  req.seeds = {1, 2};
  req.points = {repose(1e-7), repose(2e-7), repose(1e-7)};
  req.points[2].params["restitution"] = 1.0;  // the fake executor's instability trigger
  auto out = sim_->evaluate(req);
  ASSERT_TRUE(out.ok()) << out.error().to_string();
  ASSERT_EQ(out->size(), 3u);
  // The fake's angle: 35 + 6e6 F + 0.01 (seed mod 7); seeds 1 and 2.
  const auto& a = (*out)[0].at("repose_angle_deg");
  EXPECT_EQ(a.replicates, 2);
  EXPECT_NEAR(a.mean, 35 + 0.6 + 0.015, 1e-12);
  EXPECT_NEAR(a.std_error, 0.005, 1e-12);  // sd 0.00707 / sqrt(2)
  EXPECT_NEAR((*out)[1].at("porosity").mean, 0.45 + 2e-3, 1e-12);
  EXPECT_TRUE((*out)[2].empty());
  ASSERT_EQ(sim_->warnings().size(), 2u);
  EXPECT_NE(sim_->warnings()[0].find("unstable"), std::string::npos) << sim_->warnings()[0];
  EXPECT_EQ(sim_->cost().simulations, 6);
  EXPECT_EQ(sim_->cost().reused, 0);
  EXPECT_EQ(sim_->sweep_ids().size(), 1u);

  // The same points again: the succeeded runs come from the database.
  auto again = sim_->evaluate(req);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(sim_->cost().reused, 4);
  EXPECT_EQ(sim_->cost().simulations, 8);  // the two failed ones ran again
  EXPECT_EQ((*again)[0].at("repose_angle_deg").mean, a.mean);

  // A point the server refuses (too many particles) is left out alone.
  loop::SimRequest big;
  big.seeds = {5};
  big.points = {repose(3e-7), repose(3e-7)};
  big.points[1].params["max_particles"] = 1e6;
  auto b = sim_->evaluate(big);
  ASSERT_TRUE(b.ok()) << b.error().to_string();
  EXPECT_EQ((*b)[0].at("repose_angle_deg").replicates, 1);
  EXPECT_TRUE(std::isnan((*b)[0].at("repose_angle_deg").std_error));
  EXPECT_TRUE((*b)[1].empty());
  EXPECT_NE(sim_->warnings().back().find("refused"), std::string::npos) << sim_->warnings().back();
}

// The server restarted while a batch runs (demd stopped and started again on the same
// database): the simulator waits for it, follows the stored jobs to the end and returns
// every run, where it used to stop with "following sweep: CANCELLED".
TEST(ServerSimulatorRestart, FollowsTheBatchThroughAServerRestart) {
  TempDir dir;
  server::ServerConfig c = local_config(dir.file("restart.db"), 1);
  auto first = server::DemServer::start(c, std::make_unique<FakeExecutor>(1.0));
  ASSERT_TRUE(first.ok()) << first.error().to_string();
  const int port = (*first)->port();
  auto stub = make_stub("127.0.0.1:" + std::to_string(port));
  client::ServerSimulatorOptions o;
  o.preset = "test";
  o.poll_s = 0.05;
  o.reconnect_s = 30;
  std::ostringstream log;
  o.progress = &log;
  client::ServerSimulator sim(*stub, [] { return std::make_unique<grpc::ClientContext>(); }, o);
  loop::SimRequest req;
  req.seeds = {1, 2};
  for (double f : {1e-7, 2e-7}) {
    loop::SimPoint p;
    p.experiment = loop::Experiment::kRepose;
    p.params = {{"adhesion_force", f}, {"sim_time", 0.3}};  // 0.3 s a run on the fake
    req.points.push_back(p);
  }
  Result<std::vector<loop::SimOutcome>> out = std::vector<loop::SimOutcome>{};
  std::thread follower([&] { out = sim.evaluate(req); });
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  first->reset();  // the server goes away with jobs queued and one running
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  c.listen = "127.0.0.1:" + std::to_string(port);
  auto second = server::DemServer::start(c, std::make_unique<FakeExecutor>(1.0));
  ASSERT_TRUE(second.ok()) << second.error().to_string();
  follower.join();
  ASSERT_TRUE(out.ok()) << out.error().to_string() << "\n" << log.str();
  ASSERT_EQ(out->size(), 2u);
  for (const auto& point : *out) EXPECT_EQ(point.at("repose_angle_deg").replicates, 2);
  EXPECT_NE(log.str().find("server unreachable"), std::string::npos) << log.str();
}

}  // namespace
}  // namespace dem::test
