// The thread split of the force phase (dem/thread_split.hpp): runs cover every particle
// once, and the bounds move to where the measured times would have been equal.
#include <gtest/gtest.h>

#include "dem/thread_split.hpp"

namespace dem {
namespace {

TEST(ThreadSplit, RunsCoverEveryParticleOnceForAnyTeam) {
  ThreadSplit split;
  split.reset({0.0, 0.3, 0.55, 1.0});
  for (int team : {1, 2, 3}) {
    std::size_t next = 0;
    for (int t = 0; t < team; ++t) {
      const auto [b, e] = split.range(t, team, 1001);
      EXPECT_EQ(b, next) << "team " << team << " thread " << t;
      EXPECT_LE(b, e);
      next = e;
    }
    EXPECT_EQ(next, 1001u) << "team " << team;
  }
  EXPECT_EQ(split.range(1, 3, 1000), (std::pair<std::size_t, std::size_t>{300, 550}));
}

TEST(ThreadSplit, BoundMovesHalfwayToWhereTimesWouldBeEqual) {
  // Two runs of half the particles each, the first taking three times as long: with the
  // time spread evenly over each run (cost density 3 on [0, 1/2], 1 on [1/2, 1]), equal
  // times put the bound at b = 1/3 (3 b = 3 (1/2 - b) + 1/2), and it moves halfway there.
  ThreadSplit split;
  split.reset({0.0, 0.5, 1.0});
  split.record(0, 3.0 * 0.5);
  split.record(1, 1.0 * 0.5);
  split.rebalance();
  EXPECT_DOUBLE_EQ(split.bounds()[1], 0.5 + 0.5 * (1.0 / 3.0 - 0.5));
  // Step after step on a fixed profile (density 3 below 0.25, 1 above: equal times at
  // b = 0.25) the bound converges there.
  auto cost = [](double x) { return x < 0.25 ? 3.0 * x : 0.75 + (x - 0.25); };
  for (int step = 0; step < 40; ++step) {
    const double b = split.bounds()[1];
    split.record(0, cost(b));
    split.record(1, cost(1.0) - cost(b));
    split.rebalance();
  }
  EXPECT_NEAR(split.bounds()[1], 0.25, 1e-3);
}

TEST(ThreadSplit, NoTimesLeaveTheBoundsAsTheyAre) {
  ThreadSplit split;
  split.reset({0.0, 0.2, 0.7, 1.0});
  split.rebalance();  // nothing recorded
  EXPECT_EQ(split.bounds(), (std::vector<double>{0.0, 0.2, 0.7, 1.0}));
  split.record(0, 1.0);
  split.record(1, 1.0);
  split.record(2, 1.0);
  split.rebalance();  // already equal
  EXPECT_NEAR(split.bounds()[1], 0.2, 1e-15);
  EXPECT_NEAR(split.bounds()[2], 0.7, 1e-15);
}

}  // namespace
}  // namespace dem
