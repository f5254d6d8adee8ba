#!/usr/bin/env bash
# The main job on the embedded default: builds the project (scripts/setup.sh), starts demd
# on a local SQLite file (loopback, no TLS or tokens: a single-user local set-up), and
# repeats the seed's central experiment: the angle of repose, the heap's porosity and the
# short feeder's alpha = X/N without adhesion and at 1e-6 N (the seed's angles rose over
# 0 .. 1e-6 N), three seeds each, printed as mean ± standard error over the seeds. Stops the server it started.
#   DEM_DEMO_PRESET=quick (default, ~20 min on 2 cores) | test (seconds, the machinery
#   only: its 6 mm particles are not physics) | paper (hours)
#   DEM_DEMO_DB=demo.db  DEM_DEMO_PORT=50561  DEM_DEMO_SEEDS=3  DEM_DEMO_FORCES=0,1e-6
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
preset=${DEM_DEMO_PRESET:-quick}
db=${DEM_DEMO_DB:-demo.db}
port=${DEM_DEMO_PORT:-50561}
export DEM_SERVER=127.0.0.1:$port
bin=build
"$bin/server/demd" --db "$db" --listen "127.0.0.1:$port" --workers 2 --threads-per-job 1 --insecure \
  > demo-demd.log 2>&1 &
demd_pid=$!
trap 'kill -TERM $demd_pid 2>/dev/null; wait $demd_pid 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do
  "$bin/client/demctl" list --limit 1 >/dev/null 2>&1 && break
  sleep 0.1
done
echo "== demd on $DEM_SERVER, database $db, preset $preset (log: demo-demd.log)"

ctl() { "$bin/client/demctl" "$@"; }
# One bar per sweep with done/running/queued and an ETA from the jobs' own progress.
wait_sweep() { ctl watch --sweep "$1"; }
seeds=${DEM_DEMO_SEEDS:-3}
forces=${DEM_DEMO_FORCES:-0,1e-6}  # each further level adds about 10 min at quick
echo "== submitting: repose and short feeder at adhesion $forces N, $seeds seeds each"
repose=$(ctl sweep repose --preset "$preset" --vary adhesion_force=$forces --replicates "$seeds")
feeder=$(ctl sweep short_feeder --preset "$preset" --vary adhesion_force=$forces --replicates "$seeds")
start=$(date +%s)
wait_sweep "$repose"
wait_sweep "$feeder"
echo "   both sweeps done in $(( $(date +%s) - start )) s"
echo
echo "== repose: angle of repose and heap porosity against adhesion (sweep $repose; mean ± s.e. over seeds)"
ctl results --sweep "$repose" --summary --columns repose_angle_deg,porosity,bulk_density_kg_m3,bond_number,settled
echo
echo "== short feeder: alpha = X/N and hold-up against adhesion (sweep $feeder; mean ± s.e. over seeds)"
ctl results --sweep "$feeder" --summary --columns alpha_g_per_rev,feed_rate_g_s,holdup_g,porosity,bond_number
echo
ctl plot --sweep "$repose" --x adhesion_force --y repose_angle_deg --out demo-repose.html 2>/dev/null
ctl plot --sweep "$feeder" --x adhesion_force --y alpha_g_per_rev --out demo-alpha.html 2>/dev/null
echo "== plots (open in a browser): demo-repose.html (angle), demo-alpha.html (alpha), mean ± s.e. over seeds"
echo
echo "The seed (potato starch, 0 -> 1e-6 N): the angle and the porosity rise with adhesion and alpha falls."
echo "The adhesion forces are the real grains', carried to the model's particles with the contact area so that"
echo "the bed's cohesive stress is the powder's (adhesion_scaling=area); bond_number is F_adh/(m g) of a model"
echo "particle. A reduced-scale model: see docs/jobs.md."
