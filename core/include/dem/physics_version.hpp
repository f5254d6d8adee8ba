#pragma once
// The physics version: the name of the model a result comes from. It is the server's
// cache key together with the spec hash, so a result stays valid across commits that do
// not change a single bit of any result (a refactor, a docs or a service change), and is
// retired, visibly, by one that does. Change it whenever the numbers change: the contact
// law, an integrator, a job's geometry or measurement, a default. The golden test
// (tests/jobs/test_physics_golden.cpp) hashes bit-exact results of every job kind and of
// a set of contact trajectories and fails when they change while this stays the same.
namespace dem {

// History (the newest last): "2026.12-a" the contact law averaged over the step where a
// contact begins or ends, damping solved for the integrator, clamped dashpot and Bond
// scaling of adhesion by default (issue 17). "2026.12-b" adhesion carried to the model's
// size by the contact area (cohesive stress kept, `adhesion_scaling = area`) by default.
// "2026.12-c" a repose heap settles until 99 % of its particles are still and is at rest
// when 95 % are. "2026.12-d" the tangential dashpot at 2/7 of the normal one (a frictional
// bed rests at the jobs' step); the repose tester's table randomly rough and, at quick and
// paper, its powder poured from a point 3 d above the heap's top; a feeder whose hold-up
// still drifts runs on window by window (max_extra_windows), its drift measured over its
// last windows. Earlier results carry no physics version.
inline constexpr const char* kPhysicsVersion = "2026.12-d";

}  // namespace dem
