#!/usr/bin/env bash
# Cost of the short screw feeder with 3 mm spheres: LIGGGHTS 3.8.0 against the project's
# `demrun short_feeder`, in the same run. Cost = wall seconds per simulated second.
#
#   bench/vs_liggghts_feeder.sh [--sim-time 0.5] [--ranks 2] [--threads 2] [--rps 0.8]
#                               [--rpm-scale 4] [--fill-time 0.1] [--workdir DIR]
#                               [--liggghts-only | --ours-only] [--no-build] [--no-install]
#
# --sim-time is the simulated time with the screw turning (LIGGGHTS first fills the hopper
# for 2 x --fill-time with the screw at rest; that part is reported but not in the ratio).
# demrun runs twice, with --sim-time and twice that; the difference is the cost of
# --sim-time of turning alone (its set-up and fill are not in the ratio either).
# The screw turns at rps x rpm_scale revolutions per second (default 0.8 x 4 = 3.2 rps).
# Environment: DEMRUN (path of demrun; default: on PATH or under build/), DEMRUN_ARGS
# (extra arguments for demrun), LIGGGHTS, MPIRUN, MPIRUN_FLAGS.
# Exit status 3: the project side was asked for but could not be run (no number faked).
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(dirname "$HERE")
DECKS=$HERE/liggghts

SIM_TIME=0.5
FILL_TIME=0.1
RANKS=2
THREADS=2
RPS=0.8
RPM_SCALE=4
DP=0.003
DT=6.156e-6
WORK=${BENCH_WORKDIR:-$ROOT/build/bench-liggghts-feeder}
RUN_LIGGGHTS=1
RUN_OURS=1
DO_BUILD=1
DO_INSTALL=1
LIGGGHTS=${LIGGGHTS:-liggghts}
MPIRUN=${MPIRUN:-mpirun}
export OMPI_MCA_btl_vader_single_copy_mechanism=${OMPI_MCA_btl_vader_single_copy_mechanism:-none}

usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit "${1:-0}"; }
die() { echo "vs_liggghts_feeder: $*" >&2; exit 1; }
is_num() { [[ $1 =~ ^[0-9]*\.?[0-9]+([eE][-+]?[0-9]+)?$ ]]; }

while [[ $# -gt 0 ]]; do
  case $1 in
    --sim-time) SIM_TIME=$2; shift 2 ;;
    --fill-time) FILL_TIME=$2; shift 2 ;;
    --ranks) RANKS=$2; shift 2 ;;
    --threads) THREADS=$2; shift 2 ;;
    --rps) RPS=$2; shift 2 ;;
    --rpm-scale) RPM_SCALE=$2; shift 2 ;;
    --workdir) WORK=$2; shift 2 ;;
    --liggghts-only) RUN_OURS=0; shift ;;
    --ours-only) RUN_LIGGGHTS=0; shift ;;
    --no-build) DO_BUILD=0; shift ;;
    --no-install) DO_INSTALL=0; shift ;;
    -h|--help) usage 0 ;;
    *) echo "unknown option: $1" >&2; usage 2 ;;
  esac
done
for v in "$SIM_TIME" "$FILL_TIME" "$RPS" "$RPM_SCALE"; do is_num "$v" || die "not a number: '$v'"; done
[[ $RANKS =~ ^[1-9][0-9]*$ && $THREADS =~ ^[1-9][0-9]*$ ]] || die "--ranks/--threads need positive integers"
PERIOD=$(awk -v r="$RPS" -v s="$RPM_SCALE" 'BEGIN { if (r * s <= 0) exit 1; printf "%.9g", 1 / (r * s) }') \
  || die "rps x rpm_scale must be positive"
mkdir -p "$WORK"

# ------------------------------------------------------------------ LIGGGHTS side
ensure_liggghts() {
  if command -v "$LIGGGHTS" >/dev/null && command -v "$MPIRUN" >/dev/null; then return; fi
  [[ $DO_INSTALL == 1 ]] || die "liggghts/mpirun not found and --no-install given"
  local sudo=""
  [[ $(id -u) == 0 ]] || sudo=sudo
  echo "== installing LIGGGHTS and Open MPI from Debian" >&2
  $sudo apt-get -o DPkg::Lock::Timeout=900 install -y liggghts openmpi-bin >"$WORK/apt.log" 2>&1 \
    || { tail -20 "$WORK/apt.log" >&2; die "apt-get install liggghts openmpi-bin failed (log: $WORK/apt.log)"; }
}

# Sets L_COST (wall s per simulated s, screw turning), L_NP (mean particle count then),
# L_NP_END, L_PSS (particle-steps/s), L_FILL_COST (fill phase), L_WALL (whole run).
run_liggghts() {
  local run=$WORK/liggghts
  rm -rf "$run"; mkdir -p "$run"
  cp "$DECKS/feeder.lmp" "$DECKS/materials.lmp" "$run/"
  python3 "$DECKS/feeder_stl.py" --out "$run/meshes" >"$run/meshes.txt"
  echo "== LIGGGHTS feeder on $RANKS rank(s): fill 2 x $FILL_TIME s, then $SIM_TIME s at $(awk -v p="$PERIOD" 'BEGIN{printf "%.3g", 1/p}') rps" >&2
  local t0=$SECONDS
  # shellcheck disable=SC2086
  if ! (cd "$run" && "$MPIRUN" --allow-run-as-root -np "$RANKS" ${MPIRUN_FLAGS:-} "$LIGGGHTS" -echo none \
          -log "$run/log.liggghts" -in feeder.lmp -var PERIOD "$PERIOD" -var TSIM "$SIM_TIME" \
          -var TFILL "$FILL_TIME" -var DT "$DT" -var dp "$DP") >"$run/screen.txt" 2>&1; then
    grep -h ERROR "$run/screen.txt" "$run/log.liggghts" >&2 || true
    die "LIGGGHTS feeder run failed (logs: $run)"
  fi
  L_WALL=$((SECONDS - t0))
  read -r L_COST L_NP L_NP_END L_PSS L_FILL_COST < <(awk -v dt="$DT" '
    /^PROD_START/ { prod = 1; n = 0; sum = 0 }
    prod && $1 ~ /^[0-9]+$/ && NF >= 7 { sum += $3; n++ }
    /^Loop time of/ { k++; t[k] = $4; s[k] = $9; a[k] = $12 }
    END {
      if (k < 3 || n == 0) exit 1
      tp = t[k]; sp = s[k]
      printf "%.1f %.0f %d %.4e %.1f\n", tp / (sp * dt), sum / n, a[k], (sum / n) * sp / tp,
             (t[1] + t[2]) / ((s[1] + s[2]) * dt)
    }' "$run/log.liggghts") || die "could not read the timings from $run/log.liggghts"
  local trough
  trough=$(sed -n 's/^PROD_DONE.* trough=\([0-9]*\).*/\1/p' "$run/log.liggghts" | tail -1)
  echo "   done in ${L_WALL} s wall; ${L_NP_END} particles at the end, ${trough:-?} of them in the trough" >&2
}

# ------------------------------------------------------------------ project side
# Kept separate so that it is easy to adapt to demrun's interface. Sets O_COST, O_NP,
# O_PSS, O_WALL, or O_MISSING with the reason it could not run.
find_demrun() {
  if [[ -n ${DEMRUN:-} ]]; then [[ -x $DEMRUN ]] && { echo "$DEMRUN"; return; }; return 1; fi
  if command -v demrun >/dev/null; then command -v demrun; return; fi
  local f
  f=$(find "$ROOT/build" -maxdepth 5 -type f -name demrun -perm -u+x 2>/dev/null | head -1)
  [[ -n $f ]] && { echo "$f"; return; }
  return 1
}

run_ours() {
  O_MISSING=""
  local demrun
  if ! demrun=$(find_demrun) && [[ $DO_BUILD == 1 && -z ${DEMRUN:-} && -f $ROOT/CMakeLists.txt ]]; then
    echo "== building demrun (log: $WORK/build.log)" >&2
    { [[ -f $ROOT/build/CMakeCache.txt ]] || cmake -S "$ROOT" -B "$ROOT/build" -DCMAKE_BUILD_TYPE=Release; } \
      >"$WORK/build.log" 2>&1 \
      && cmake --build "$ROOT/build" --target demrun -j "$(nproc)" >>"$WORK/build.log" 2>&1 || true
    demrun=$(find_demrun) || true
  fi
  if [[ -z ${demrun:-} ]]; then
    O_MISSING="demrun not found (DEMRUN=${DEMRUN:-unset}; not on PATH; no build/**/demrun and no demrun target built)"
    return
  fi
  # Two runs, with SIM_TIME and 2 x SIM_TIME of turning: their difference is the cost of
  # SIM_TIME of turning alone, without the set-up and the fill (as for LIGGGHTS, whose
  # fill phase is reported apart).
  local long_time
  long_time=$(awk -v t="$SIM_TIME" 'BEGIN { printf "%.6g", 2 * t }')
  local -a parsed_runs=()
  local t
  for t in "$SIM_TIME" "$long_time"; do
    local out=$WORK/demrun_$t.json err=$WORK/demrun_$t.stderr
    local -a cmd=("$demrun" short_feeder --set "particle_diameter=$DP" --set "rps=$RPS"
                  --set "rpm_scale=$RPM_SCALE" --set "sim_time=$t" --json)
    # shellcheck disable=SC2206
    [[ -n ${DEMRUN_ARGS:-} ]] && cmd+=($DEMRUN_ARGS)
    echo "== project: OMP_NUM_THREADS=$THREADS ${cmd[*]}" >&2
    if ! OMP_NUM_THREADS=$THREADS "${cmd[@]}" >"$out" 2>"$err"; then
      tail -5 "$err" >&2
      O_MISSING="demrun failed (stderr: $err)"
      return
    fi
    # JobResult as protobuf JSON: proto field names or lowerCamelCase, int64 as strings.
    local parsed
    if ! parsed=$(python3 - "$out" <<'PY'
import json, sys
doc = json.loads(open(sys.argv[1]).read())
prov = doc.get('provenance', {})
def get(*names):
    for n in names:
        if n in prov:
            return float(prov[n])
    sys.exit('provenance lacks ' + names[0])
print('%.6f %.6e %.6e' % (get('wall_seconds', 'wallSeconds'), get('particle_steps', 'particleSteps'), get('dt')))
PY
    ); then
      O_MISSING="could not read wall_seconds/particle_steps/dt from $out"
      return
    fi
    parsed_runs+=("$parsed")
  done
  read -r O_COST O_NP O_PSS O_WALL < <(awk -v a="${parsed_runs[0]}" -v b="${parsed_runs[1]}" -v t="$SIM_TIME" '
    BEGIN {
      split(a, r1, " "); split(b, r2, " ")
      w = r2[1] - r1[1]; ps = r2[2] - r1[2]; dt = r2[3]
      if (w <= 0) { print "n/a n/a n/a n/a"; exit }
      printf "%.1f %.0f %.4e %.1f\n", w / t, ps * dt / t, ps / w, w
    }')
}

# ------------------------------------------------------------------ main
L_COST="n/a"; L_NP="n/a"; L_NP_END="n/a"; L_PSS="n/a"; L_FILL_COST="n/a"; L_WALL="n/a"
O_COST="n/a"; O_NP="n/a"; O_PSS="n/a"; O_WALL="n/a"; O_MISSING=""
if [[ $RUN_LIGGGHTS == 1 ]]; then ensure_liggghts; run_liggghts; fi
if [[ $RUN_OURS == 1 ]]; then run_ours; else O_MISSING="--liggghts-only"; fi

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (a + 0 > 0 && b + 0 > 0) printf "%.3f", a / b; else print "n/a" }'; }
RESULTS="$WORK/results_$(date -u +%Y%m%dT%H%M%SZ).txt"
{
  echo "# vs_liggghts_feeder $(date -u +%Y-%m-%dT%H:%M:%SZ) on $(hostname) ($(nproc) cores)"
  echo "# short feeder, d = $DP m, screw $(awk -v p="$PERIOD" 'BEGIN{printf "%.4g", 1/p}') rps (rps $RPS x rpm_scale $RPM_SCALE), $SIM_TIME s simulated with the screw turning"
  printf '%-10s %8s %22s %14s %18s %10s\n' side cores "wall_s/sim_s" particles "particle-steps/s" wall_s
  printf '%-10s %8s %22s %14s %18s %10s\n' LIGGGHTS "$RANKS" "$L_COST" "$L_NP" "$L_PSS" "$L_WALL"
  printf '%-10s %8s %22s %14s %18s %10s\n' ours "$THREADS" "$O_COST" "$O_NP" "$O_PSS" "$O_WALL"
  echo "cost ratio ours/LIGGGHTS (wall s per sim s; target <= 0.25): $(ratio "$O_COST" "$L_COST")"
  echo "speed ratio ours/LIGGGHTS (particle-steps/s): $(ratio "$O_PSS" "$L_PSS")"
  [[ $RUN_LIGGGHTS == 1 ]] && echo "# LIGGGHTS: particles = mean while the screw turned ($L_NP_END at the end); fill phase (screw at rest) cost $L_FILL_COST wall s/sim s"
  [[ -z $O_MISSING ]] && echo "# ours: the turning phase alone, from two runs of $SIM_TIME s and twice that (their difference); dt as the job chooses it (0.05 of the contact time) unless DEMRUN_ARGS sets dt_fraction; LIGGGHTS dt = $DT s"
  [[ -z $O_MISSING ]] || echo "# ours: NOT RUN - $O_MISSING"
} | tee "$RESULTS"
echo "(logs and this table: $WORK)" >&2
[[ -z $O_MISSING || $RUN_OURS == 0 ]] || exit 3
