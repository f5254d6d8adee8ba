// Units below the RPC layer: Params by name, sweep expansion, the SQLite store.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include "dem/server/params_text.hpp"
#include "dem/server/store.hpp"
#include "dem/server/sweep.hpp"
#include "test_support.hpp"

namespace dem::server {
namespace {

TEST(ParamsText, SetsFieldsByNameAndType) {
  v1::Params p;
  ASSERT_TRUE(set_param(p, "rps", "0.4", "x").ok());
  ASSERT_TRUE(set_param(p, "max_particles", "1200", "x").ok());
  ASSERT_TRUE(set_param(p, "limit_force", "true", "x").ok());
  ASSERT_TRUE(set_param(p, "rolling_model", "epsd", "x").ok());
  EXPECT_DOUBLE_EQ(p.rps(), 0.4);
  EXPECT_EQ(p.max_particles(), 1200);
  EXPECT_TRUE(p.limit_force());
  EXPECT_EQ(p.rolling_model(), "epsd");
  EXPECT_EQ(param_text(p, "rps"), "0.4");
  EXPECT_EQ(param_text(p, "rolling_model"), "epsd");
  EXPECT_EQ(param_text(p, "pitch"), "");
}

TEST(ParamsText, RefusesUnknownKeysAndBadValuesNamingTheField) {
  v1::Params p;
  auto unknown = set_param(p, "no_such_param", "1", "set[0]");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.error().code, Error::Code::kInvalidArgument);
  EXPECT_EQ(unknown.error().field, "set[0]");
  EXPECT_NE(unknown.error().message.find("no_such_param"), std::string::npos);
  for (const char* bad : {"abc", "1.0x", "", "nan", "inf", " 1"}) {
    EXPECT_FALSE(set_param(p, "rps", bad, "f").ok()) << bad;
  }
  EXPECT_FALSE(set_param(p, "max_particles", "1.5", "f").ok());
  EXPECT_FALSE(set_param(p, "limit_force", "maybe", "f").ok());
  EXPECT_FALSE(p.has_rps());
}

v1::SubmitSweepRequest sweep_request() {
  v1::SubmitSweepRequest req;
  req.mutable_base()->set_kind(v1::SHORT_FEEDER);
  auto* a = req.add_axes();
  a->set_param("rps");
  a->add_values("0.4");
  a->add_values("0.8");
  auto* b = req.add_axes();
  b->set_param("adhesion_force");
  b->add_values("0");
  b->add_values("1e-8");
  b->add_values("1e-6");
  req.set_replicates(2);
  return req;
}

TEST(Sweep, CartesianProductTimesReplicatesWithSeeds) {
  auto members = expand_sweep(sweep_request(), 100);
  ASSERT_TRUE(members.ok());
  ASSERT_EQ(members->size(), 2u * 3u * 2u);
  const auto& first = members->front();
  EXPECT_DOUBLE_EQ(first.spec.params().rps(), 0.4);
  EXPECT_DOUBLE_EQ(first.spec.params().adhesion_force(), 0.0);
  EXPECT_EQ(first.spec.seed(), 1u);  // unseeded base: seeds start at 1
  EXPECT_EQ((*members)[1].spec.seed(), 2u);
  EXPECT_EQ((*members)[1].replicate, 1);
  const auto& last = members->back();
  EXPECT_DOUBLE_EQ(last.spec.params().rps(), 0.8);
  EXPECT_DOUBLE_EQ(last.spec.params().adhesion_force(), 1e-6);
  EXPECT_EQ(last.point.at("adhesion_force"), "1e-6");
}

TEST(Sweep, RefusesEmptyHugeUnknownAndRepeated) {
  auto req = sweep_request();
  auto too_big = expand_sweep(req, 11);
  ASSERT_FALSE(too_big.ok());
  EXPECT_EQ(too_big.error().field, "axes");

  v1::SubmitSweepRequest empty = req;
  empty.clear_axes();
  EXPECT_EQ(expand_sweep(empty, 100).error().field, "axes");

  v1::SubmitSweepRequest unknown = req;
  unknown.mutable_axes(1)->set_param("stickiness");
  EXPECT_EQ(expand_sweep(unknown, 100).error().field, "axes[1].param");

  v1::SubmitSweepRequest repeated = req;
  repeated.mutable_axes(1)->set_param("rps");
  EXPECT_EQ(expand_sweep(repeated, 100).error().field, "axes[1].param");

  v1::SubmitSweepRequest no_values = req;
  no_values.mutable_axes(0)->clear_values();
  EXPECT_EQ(expand_sweep(no_values, 100).error().field, "axes[0].values");

  v1::SubmitSweepRequest bad_value = req;
  bad_value.mutable_axes(1)->set_values(2, "lots");
  EXPECT_EQ(expand_sweep(bad_value, 100).error().field, "axes[1].values[2]");

  v1::SubmitSweepRequest bad_reps = req;
  bad_reps.set_replicates(-1);
  EXPECT_EQ(expand_sweep(bad_reps, 100).error().field, "replicates");

  // Many large axes must not overflow the size check.
  v1::SubmitSweepRequest huge = req;
  huge.clear_axes();
  for (const char* name : {"rps", "pitch", "density", "restitution", "friction_pp", "friction_pw"}) {
    auto* ax = huge.add_axes();
    ax->set_param(name);
    for (int i = 1; i <= 2000; ++i) ax->add_values(std::to_string(i));
  }
  EXPECT_EQ(expand_sweep(huge, 1000).error().field, "axes");
}

TEST(Sweep, ExplicitPointsTimesReplicates) {
  v1::SubmitSweepRequest req;
  req.mutable_base()->set_kind(v1::REPOSE);
  req.mutable_base()->set_seed(7);
  req.set_replicates(2);
  auto& a = *req.add_points()->mutable_values();
  a["adhesion_force"] = "1e-7";
  a["rolling_model"] = "epsd";
  (*req.add_points()->mutable_values())["adhesion_force"] = "3e-6";
  auto members = expand_sweep(req, 100);
  ASSERT_TRUE(members.ok()) << members.error().to_string();
  ASSERT_EQ(members->size(), 4u);
  EXPECT_DOUBLE_EQ((*members)[0].spec.params().adhesion_force(), 1e-7);
  EXPECT_EQ((*members)[0].spec.params().rolling_model(), "epsd");
  EXPECT_EQ((*members)[0].spec.seed(), 7u);
  EXPECT_EQ((*members)[1].spec.seed(), 8u);
  EXPECT_EQ((*members)[1].replicate, 1);
  EXPECT_DOUBLE_EQ((*members)[3].spec.params().adhesion_force(), 3e-6);
  EXPECT_FALSE((*members)[3].spec.params().has_rolling_model());  // points do not leak into each other
  EXPECT_EQ((*members)[3].point.at("adhesion_force"), "3e-6");

  EXPECT_EQ(expand_sweep(req, 3).error().field, "points");  // 4 jobs > 3
  v1::SubmitSweepRequest both = req;
  both.add_axes()->set_param("rps");
  EXPECT_EQ(expand_sweep(both, 100).error().field, "points");
  v1::SubmitSweepRequest unknown = req;
  (*unknown.mutable_points(1)->mutable_values())["stickiness"] = "3";
  EXPECT_EQ(expand_sweep(unknown, 100).error().field, "points[1].values");
  v1::SubmitSweepRequest bad = req;
  (*bad.mutable_points(0)->mutable_values())["adhesion_force"] = "lots";
  EXPECT_EQ(expand_sweep(bad, 100).error().field, "points[0].values[adhesion_force]");
}

NewJob new_job(double rps, const std::string& hash) {
  NewJob j;
  j.spec.set_kind(v1::SHORT_FEEDER);
  j.resolved = j.spec;
  j.resolved.mutable_params()->set_rps(rps);
  j.spec_hash = hash;
  j.code_version = "v";
  j.physics_version = "p";
  return j;
}

TEST(Store, MigratesOnceAndReopens) {
  test::TempDir dir;
  const auto path = dir.file("a.db");
  {
    auto store = Store::open(path);
    ASSERT_TRUE(store.ok()) << store.error().to_string();
    EXPECT_EQ((*store)->schema_version(), Store::kSchemaVersion);
  }
  auto again = Store::open(path);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)->schema_version(), Store::kSchemaVersion);
}

TEST(Store, RefusesNewerSchema) {
  test::TempDir dir;
  const auto path = dir.file("b.db");
  { ASSERT_TRUE(Store::open(path).ok()); }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_exec(db, "PRAGMA user_version = 99", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  auto store = Store::open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.error().code, Error::Code::kFailedPrecondition);
}

// Fair share at equal priority: alice's sweep of four came first, but once one of hers
// runs, bob's single job (none of his running) goes before her next; priority still wins.
TEST(Store, EqualPriorityIsSharedBetweenUsers) {
  test::TempDir dir;
  auto store = std::move(*Store::open(dir.file("fair.db")));
  SubmitOptions alice{0, "alice", false, 100};
  SubmitOptions bob{0, "bob", false, 100};
  SubmitOptions carol_urgent{5, "carol", false, 100};
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.40, "a1"), new_job(0.41, "a2"), new_job(0.42, "a3"),
                                           new_job(0.43, "a4")}, alice).ok());
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.60, "b1")}, bob).ok());
  auto owner_of = [&](const ClaimedJob& c) { return store->get_job(c.id)->owner(); };
  auto first = store->claim_next();
  ASSERT_TRUE(first.ok() && first->has_value());
  EXPECT_EQ(owner_of(**first), "alice");  // the oldest, nobody running yet
  auto second = store->claim_next();
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_EQ(owner_of(**second), "bob");  // was behind three more of alice's
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.70, "c1")}, carol_urgent).ok());
  auto third = store->claim_next();
  ASSERT_TRUE(third.ok() && third->has_value());
  EXPECT_EQ(owner_of(**third), "carol");  // a higher priority before any share
  auto fourth = store->claim_next();
  ASSERT_TRUE(fourth.ok() && fourth->has_value());
  EXPECT_EQ(owner_of(**fourth), "alice");  // then alice's, the only ones left
}

TEST(Store, QueueOrderStaleFinishAndRecovery) {
  test::TempDir dir;
  auto store = std::move(*Store::open(dir.file("c.db")));
  SubmitOptions low{0, "alice", false, 100};
  SubmitOptions high{5, "bob", false, 100};
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.4, "h1")}, low).ok());
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.6, "h2")}, high).ok());
  auto first = store->claim_next();
  ASSERT_TRUE(first.ok() && first->has_value());
  EXPECT_DOUBLE_EQ((*first)->resolved.params().rps(), 0.6);  // higher priority first
  // A crash: the RUNNING job goes back to the queue, and the old attempt cannot finish it.
  auto recovered = store->recover_running("test restart");
  ASSERT_TRUE(recovered.ok());
  ASSERT_EQ(recovered->size(), 1u);
  auto again = store->claim_next();
  ASSERT_TRUE(again.ok() && again->has_value());
  EXPECT_EQ((*again)->id, (*first)->id);
  EXPECT_EQ((*again)->attempt, (*first)->attempt + 1);
  v1::JobResult r;
  auto* s = r.add_scalars();
  s->set_name("feed_rate_g_s");
  s->set_value(1.2);
  EXPECT_FALSE(*store->finish_succeeded((*first)->id, (*first)->attempt, r));
  EXPECT_TRUE(*store->finish_succeeded((*again)->id, (*again)->attempt, r));
  EXPECT_FALSE(*store->finish_succeeded((*again)->id, (*again)->attempt, r));  // once only
  auto job = store->get_job((*again)->id);
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(job->state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(job->owner(), "bob");

  // Same hash and code version: answered from the database, with the result copied.
  auto cached = store->submit(std::nullopt, {new_job(0.6, "h2")}, low);
  ASSERT_TRUE(cached.ok());
  EXPECT_TRUE(cached->cached.front());
  v1::GetResultsRequest rr;
  rr.set_job_id(cached->job_ids.front());
  auto res = store->results(rr);
  ASSERT_TRUE(res.ok());
  ASSERT_EQ(res->entries(0).result().scalars_size(), 1);
  EXPECT_DOUBLE_EQ(res->entries(0).result().scalars(0).value(), 1.2);
  SubmitOptions rerun = low;
  rerun.rerun = true;
  EXPECT_FALSE(store->submit(std::nullopt, {new_job(0.6, "h2")}, rerun)->cached.front());
}

// The same spec queued twice before either ran (two users, or a pipeline resubmitted
// while its first sweep still runs) is computed once: the copy waits while the first
// runs, and is answered from its stored result when it finishes (whatever its priority).
TEST(Store, AQueuedDuplicateWaitsForItsTwinAndIsAnsweredFromIt) {
  test::TempDir dir;
  auto store = std::move(*Store::open(dir.file("d.db")));
  SubmitOptions opt{0, "alice", false, 100};
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.4, "h1")}, opt).ok());
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.4, "h1"), new_job(0.5, "h2")}, opt).ok());
  std::vector<int64_t> answered;
  auto first = store->claim_next(&answered);
  ASSERT_TRUE(first.ok() && first->has_value());
  EXPECT_DOUBLE_EQ((*first)->resolved.params().rps(), 0.4);
  auto second = store->claim_next(&answered);  // the twin of the running job is passed over
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_DOUBLE_EQ((*second)->resolved.params().rps(), 0.5);
  auto none = store->claim_next(&answered);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
  EXPECT_TRUE(answered.empty());

  v1::JobResult r;
  auto* s = r.add_scalars();
  s->set_name("feed_rate_g_s");
  s->set_value(2.5);
  // A third copy, queued below everything else: answered with the second when the first
  // succeeds, not when its turn in the queue comes.
  SubmitOptions low = opt;
  low.priority = -5;
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.4, "h1")}, low).ok());
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.6, "h3")}, opt).ok());
  std::vector<int64_t> on_finish;
  ASSERT_TRUE(*store->finish_succeeded((*first)->id, (*first)->attempt, r, &on_finish));
  EXPECT_EQ(on_finish.size(), 2u);
  auto after = store->claim_next(&answered);
  ASSERT_TRUE(after.ok() && after->has_value());
  EXPECT_DOUBLE_EQ((*after)->resolved.params().rps(), 0.6);  // only h3 is left to run
  auto empty = store->claim_next(&answered);
  ASSERT_TRUE(empty.ok());
  EXPECT_FALSE(empty->has_value());
  EXPECT_TRUE(answered.empty());
  answered = on_finish;
  const auto twin = store->get_job(answered[0]);
  ASSERT_TRUE(twin.ok());
  EXPECT_EQ(twin->state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(twin->cached_from_job_id(), (*first)->id);
  v1::GetResultsRequest rr;
  rr.set_job_id(answered[0]);
  auto res = store->results(rr);
  ASSERT_TRUE(res.ok());
  ASSERT_EQ(res->entries(0).result().scalars_size(), 1);
  EXPECT_DOUBLE_EQ(res->entries(0).result().scalars(0).value(), 2.5);

  // A rerun is never answered from the store and never waits: it exists to recompute.
  SubmitOptions rerun = opt;
  rerun.rerun = true;
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.4, "h1")}, rerun).ok());
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.4, "h1")}, rerun).ok());
  for (int i = 0; i < 2; ++i) {
    auto again = store->claim_next(&answered);
    ASSERT_TRUE(again.ok() && again->has_value());
  }
  EXPECT_EQ(answered.size(), 2u);
}

// The cache key is spec hash + physics version: a new commit (code version) with the same
// physics reuses a result; other physics does not, and sees the stored one as stale, as
// do jobs stored before the physics version existed (migration 4 leaves theirs empty).
TEST(Store, CacheKeyIsThePhysicsVersionNotTheCommit) {
  test::TempDir dir;
  const auto path = dir.file("p.db");
  int64_t first_id = 0;
  {
    auto store = std::move(*Store::open(path, "p"));
    SubmitOptions opt{0, "alice", false, 100};
    const auto submitted = store->submit(std::nullopt, {new_job(0.4, "h1"), new_job(0.5, "h2")}, opt);
    ASSERT_TRUE(submitted.ok()) << submitted.error().to_string();
    for (int i = 0; i < 2; ++i) {
      auto claimed = store->claim_next();
      ASSERT_TRUE(claimed.ok() && claimed->has_value());
      if ((*claimed)->resolved.params().rps() == 0.4) first_id = (*claimed)->id;
      ASSERT_TRUE(*store->finish_succeeded((*claimed)->id, (*claimed)->attempt, v1::JobResult{}));
    }
    const auto first = store->get_job(first_id);
    ASSERT_TRUE(first.ok()) << first.error().to_string();
    EXPECT_FALSE(first->stale());
    EXPECT_EQ(first->physics_version(), "p");

    NewJob later_commit = new_job(0.4, "h1");
    later_commit.code_version = "w";
    const auto again = store->submit(std::nullopt, {later_commit}, opt);
    ASSERT_TRUE(again.ok()) << again.error().to_string();
    EXPECT_TRUE(again->cached.front());
    NewJob other_physics = new_job(0.4, "h1");
    other_physics.physics_version = "q";
    const auto other = store->submit(std::nullopt, {other_physics}, opt);
    ASSERT_TRUE(other.ok()) << other.error().to_string();
    EXPECT_FALSE(other->cached.front());
  }
  {
    auto store = std::move(*Store::open(path, "q"));
    const auto first = store->get_job(first_id);
    ASSERT_TRUE(first.ok()) << first.error().to_string();
    EXPECT_TRUE(first->stale());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE jobs SET physics_version = '' WHERE spec_hash = 'h2'", nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto store = std::move(*Store::open(path, "p"));
  SubmitOptions opt{0, "alice", false, 100};
  NewJob unversioned = new_job(0.5, "h2");
  unversioned.physics_version = "";
  const auto fresh = store->submit(std::nullopt, {unversioned}, opt);
  ASSERT_TRUE(fresh.ok()) << fresh.error().to_string();
  EXPECT_FALSE(fresh->cached.front());
  v1::ListJobsRequest all;
  all.set_page_size(100);
  const auto listed = store->list_jobs(all);
  ASSERT_TRUE(listed.ok()) << listed.error().to_string();
  int stale = 0;
  for (const auto& j : listed->jobs()) stale += j.stale();
  EXPECT_EQ(stale, 1);  // the pre-version job; h1 is of this server's physics
}

TEST(Store, FullQueueRollsBackTheWholeRequest) {
  test::TempDir dir;
  auto store = std::move(*Store::open(dir.file("d.db")));
  SubmitOptions opt{0, "a", false, 3};
  ASSERT_TRUE(store->submit(std::nullopt, {new_job(0.1, "a"), new_job(0.2, "b")}, opt).ok());
  NewSweep sweep;
  sweep.base.set_kind(v1::SHORT_FEEDER);
  auto full = store->submit(sweep, {new_job(0.3, "c"), new_job(0.4, "d")}, opt);
  ASSERT_FALSE(full.ok());
  EXPECT_EQ(full.error().code, Error::Code::kResourceExhausted);
  EXPECT_EQ(full.error().field, "queue");
  EXPECT_EQ(*store->count_queued(), 2);
  v1::ListSweepsRequest ls;
  EXPECT_EQ(store->list_sweeps(ls)->sweeps_size(), 0);  // the sweep row was rolled back too
}

}  // namespace
}  // namespace dem::server

namespace dem::server {
namespace {

// One emulator per name; only its owner (or an admin) replaces it; another physics
// version than the server's is stale.
TEST(Store, EmulatorsArePerNameAndOwned) {
  test::TempDir dir;
  auto store = std::move(*Store::open(dir.file("e.db"), "p"));
  v1::Emulator e;
  e.set_name("quick");
  e.set_owner("alice");
  e.set_physics_version("p");
  e.set_preset("quick");
  e.set_json("{\"x\":1}");
  e.set_runs(4);
  e.set_succeeded_runs(3);
  auto stored = store->put_emulator(e, false);
  ASSERT_TRUE(stored.ok()) << stored.error().to_string();
  EXPECT_FALSE(stored->stale());
  EXPECT_TRUE(stored->json().empty());
  v1::Emulator by_bob = e;
  by_bob.set_owner("bob");
  auto denied = store->put_emulator(by_bob, false);
  ASSERT_FALSE(denied.ok());
  EXPECT_EQ(denied.error().code, Error::Code::kPermissionDenied);
  by_bob.set_physics_version("q");
  by_bob.set_json("{\"x\":2}");
  ASSERT_TRUE(store->put_emulator(by_bob, true).ok());  // an admin may
  auto got = store->get_emulator("quick");
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->owner(), "bob");
  EXPECT_EQ(got->json(), "{\"x\":2}");
  EXPECT_TRUE(got->stale());
  EXPECT_FALSE(store->get_emulator("other").ok());
  auto list = store->list_emulators();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->emulators_size(), 1);
  EXPECT_TRUE(list->emulators(0).json().empty());
}

}  // namespace
}  // namespace dem::server
