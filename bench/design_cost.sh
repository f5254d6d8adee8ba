#!/usr/bin/env bash
# The emulator design's cost on this machine as it is now (a benchmark, not a unit test).
# From an emulator file it takes, per experiment, the succeeded run whose recorded wall
# time is that experiment's median, runs them again with demrun, one thread each and all
# at once (as demd's workers run a design), checks that each reproduces its recorded spec
# hash, and prints the wall time now against the recorded one and the design's cost at
# today's rate (each experiment's recorded mean times the ratio, times its runs in the
# design). Run it on an otherwise idle machine to measure the idle cost.
#
#   bench/design_cost.sh [EMULATOR_FILE] [BUILD_DIR]    (defaults: data/emulators/quick.json, build)
set -euo pipefail
file=${1:-data/emulators/quick.json}
build=${2:-build}
demrun=$build/core/jobs/demrun
[[ -x $demrun ]] || { echo "design_cost: no $demrun (build first: scripts/setup.sh)" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# Per experiment: $tmp/plan holds "kind seed recorded_wall_s spec_hash mean_wall_s
# design_runs point", $tmp/args.KIND demrun's arguments, one a line.
python3 - "$file" "$tmp" >"$tmp/plan" <<'PLAN'
import json, statistics, sys
j = json.load(open(sys.argv[1]))
for e in j["experiments"]:
    runs = [r for r in j["runs"] if r["experiment"] == e]
    done = [r for r in runs if r["state"] == "succeeded"]
    if not done:
        continue
    med = statistics.median(r["wall_s"] for r in done)
    r = min(done, key=lambda r: abs(r["wall_s"] - med))
    sets = {k: repr(v) for k, v in r["params"].items()}
    sets.update({k: repr(v) for k, v in j.get("fixed_params", {}).items()})
    sets.update(j.get("fixed_options", {}))
    if "rolling_friction" in r["params"]:
        sets.setdefault("rolling_model", "epsd")  # as the emulator's runs are made (emulator_file.cpp)
    if "size_spread" in r["params"]:
        sets.setdefault("size_distribution", "lognormal")
    args = [e, "--preset", j["preset"], "--seed", str(r["seed"]), "--threads", "1", "--json"]
    for k, v in sorted(sets.items()):
        args += ["--set", f"{k}={v}"]
    open(f"{sys.argv[2]}/args.{e}", "w").write("\n".join(args) + "\n")
    mean = statistics.mean(x["wall_s"] for x in done)
    print(e, r["seed"], r["wall_s"], r["spec_hash"], mean, len(runs), r["point"])
PLAN

echo "design_cost: $file, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg) before the runs"
pids=()
while read -r kind _; do
  mapfile -t args <"$tmp/args.$kind"
  "$demrun" "${args[@]}" >"$tmp/$kind.json" 2>"$tmp/$kind.err" &
  pids+=($!)
done <"$tmp/plan"
for p in "${pids[@]}"; do wait "$p" || { cat "$tmp"/*.err >&2; exit 1; }; done
echo "design_cost: load average $(cut -d' ' -f1-3 /proc/loadavg) after the runs"

python3 - "$tmp/plan" "$tmp" <<'REPORT'
import json, sys
total = 0.0
print(f"{'experiment':<14}{'point':>6}{'seed':>5}{'recorded s':>12}{'now s':>9}{'ratio':>7}  spec hash")
for line in open(sys.argv[1]):
    kind, seed, wall, hash_, mean, n, point = line.split()
    wall, mean, n = float(wall), float(mean), int(n)
    prov = json.load(open(f"{sys.argv[2]}/{kind}.json"))["provenance"]
    now = float(prov["wall_seconds"])
    same = prov["spec_hash"] == hash_
    print(f"{kind:<14}{point:>6}{seed:>5}{wall:>12.1f}{now:>9.1f}{now / wall:>7.3f}  "
          f"{'as recorded' if same else 'DIFFERENT: ' + prov['spec_hash'][:12]}")
    if not same:
        sys.exit("design_cost: the rerun is not the recorded run (its spec hash differs)")
    total += n * mean * now / wall
print(f"the design at this rate: {total / 3600:.2f} core-h, {total / 3600 / 2:.2f} h of 2 cores "
      "(per experiment: its recorded mean wall time x this run's ratio x its runs in the design)")
REPORT
