#!/usr/bin/env bash
# Side-by-side speed of LIGGGHTS 3.8.0 and the project's core_bench on the reference
# problem (a settled dense bed of 1 mm spheres; see bench/README.md), in the same run.
#
#   bench/vs_liggghts.sh [--n 20000[,90000...]] [--all-sizes] [--steps 10000] [--warmup 1000]
#                        [--cores 1,2] [--workdir DIR] [--liggghts-only | --ours-only]
#                        [--repeat 1] [--no-build] [--no-install] [--baseline PATH]
#
# --repeat R runs each pair (LIGGGHTS, then ours) R times in turn and reports the median
# of each program's figures, the ratio of the medians, and the lowest and highest ratio
# of a pair run back to back. Use it on a shared machine: on the 2-core machines this
# project uses, the same core_bench run varied by +-15 % from one minute to the next
# (1.32e7 to 1.66e7 particle-steps/s on 2 threads, 2026-12-18).
#
# --baseline PATH also runs a second core_bench (e.g. one built from an earlier commit) in
# every round, right after ours, and reports ours / baseline: a refactor's speed against
# the code before it, measured in the same minutes as LIGGGHTS.
#
# Environment: CORE_BENCH (path of core_bench; default build/core/core_bench, built if
# needed), LIGGGHTS (default liggghts), MPIRUN (default mpirun), MPIRUN_FLAGS (extra flags),
# SETTLE_RANKS (MPI ranks used to build the bed once; default 2), PIN_CPU (the CPU both
# one-core runs are pinned to; default the last one). The one-core runs are pinned to the
# same CPU because the cores of a shared virtual machine need not be equally fast (on the
# 2-core machines this project uses, one ran core_bench 20-25 % slower than the other on
# 2026-12-17), and Open MPI would otherwise bind a single rank to the first core.
# Exit status 3: core_bench was asked for but could not be built or run (no number faked).
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(dirname "$HERE")
DECKS=$HERE/liggghts

SIZES=(20000)
STEPS=10000
WARMUP=1000
REPEAT=1
CORES=(1 2)
WORK=${BENCH_WORKDIR:-$ROOT/build/bench-liggghts}
RUN_LIGGGHTS=1
RUN_OURS=1
DO_BUILD=1
DO_INSTALL=1
BASELINE=""
LIGGGHTS=${LIGGGHTS:-liggghts}
MPIRUN=${MPIRUN:-mpirun}
SETTLE_RANKS=${SETTLE_RANKS:-2}
PIN_CPU=${PIN_CPU:-$(( $(nproc) - 1 ))}
# pin_for CORES: "taskset -c PIN_CPU" for a one-core run (nothing if taskset is missing)
pin_for() { if [[ $1 == 1 ]] && command -v taskset >/dev/null; then echo "taskset -c $PIN_CPU"; fi; }
# Docker-like containers forbid the cross-memory attach Open MPI uses by default.
export OMPI_MCA_btl_vader_single_copy_mechanism=${OMPI_MCA_btl_vader_single_copy_mechanism:-none}

usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit "${1:-0}"; }
die() { echo "vs_liggghts: $*" >&2; exit 1; }
# median of the numeric arguments ("n/a" when there are none)
median() {
  printf '%s\n' "$@" | awk '$1 + 0 > 0' | sort -g \
    | awk '{ v[NR] = $1 } END { if (!NR) print "n/a"; else if (NR % 2) print v[(NR + 1) / 2];
             else printf "%.4e\n", (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}

while [[ $# -gt 0 ]]; do
  case $1 in
    --n) IFS=', ' read -r -a SIZES <<< "$2"; shift 2 ;;
    --all-sizes) SIZES=(2000 20000 90000 200000); shift ;;
    --steps) STEPS=$2; shift 2 ;;
    --warmup) WARMUP=$2; shift 2 ;;
    --repeat) REPEAT=$2; shift 2 ;;
    --cores) IFS=', ' read -r -a CORES <<< "$2"; shift 2 ;;
    --workdir) WORK=$2; shift 2 ;;
    --liggghts-only) RUN_OURS=0; shift ;;
    --ours-only) RUN_LIGGGHTS=0; shift ;;
    --no-build) DO_BUILD=0; shift ;;
    --no-install) DO_INSTALL=0; shift ;;
    --baseline) BASELINE=$2; shift 2 ;;
    -h|--help) usage 0 ;;
    *) echo "unknown option: $1" >&2; usage 2 ;;
  esac
done
for v in "$STEPS" "$WARMUP" "$REPEAT" "${SIZES[@]}" "${CORES[@]}"; do
  [[ $v =~ ^[0-9]+$ && $v -gt 0 ]] || die "expected a positive integer, got '$v'"
done

# Box floor for N particles: the reference sizes, otherwise the floor area scaled with N
# (0.05 mm^2 per particle, aspect 1.6) so that the bed stays ~19.5 mm high.
box_for() {
  case $1 in
    20000) echo "0.040 0.025" ;;
    90000) echo "0.075 0.060" ;;
    *) awk -v n="$1" 'BEGIN { a = n * 0.05e-6; lx = sqrt(a * 1.6); printf "%.6f %.6f\n", lx, a / lx }' ;;
  esac
}

ensure_liggghts() {
  if command -v "$LIGGGHTS" >/dev/null && command -v "$MPIRUN" >/dev/null; then return; fi
  [[ $DO_INSTALL == 1 ]] || die "liggghts/mpirun not found and --no-install given"
  local sudo=""
  [[ $(id -u) == 0 ]] || sudo=sudo
  echo "== installing LIGGGHTS and Open MPI from Debian"
  $sudo apt-get -o DPkg::Lock::Timeout=900 install -y liggghts openmpi-bin >"$WORK/apt.log" 2>&1 \
    || { tail -20 "$WORK/apt.log" >&2; die "apt-get install liggghts openmpi-bin failed (log: $WORK/apt.log)"; }
}

# Sets CORE_BENCH to a runnable binary, or clears it (with the reason in OURS_MISSING).
OURS_MISSING=""
ensure_core_bench() {
  if [[ -n ${CORE_BENCH_USER:-} ]]; then
    [[ -x $CORE_BENCH ]] || { OURS_MISSING="CORE_BENCH=$CORE_BENCH is not an executable"; CORE_BENCH=""; }
    return
  fi
  if [[ $DO_BUILD == 1 ]]; then
    echo "== building core_bench (log: $WORK/build.log)"
    if { [[ -f $ROOT/build/CMakeCache.txt ]] || cmake -S "$ROOT" -B "$ROOT/build" -DCMAKE_BUILD_TYPE=Release; } \
         >"$WORK/build.log" 2>&1 \
       && cmake --build "$ROOT/build" --target core_bench -j "$(nproc)" >>"$WORK/build.log" 2>&1; then
      :
    else
      echo "   build of core_bench failed; see $WORK/build.log" >&2
    fi
  fi
  [[ -x $CORE_BENCH ]] || { OURS_MISSING="no core_bench at $CORE_BENCH"; CORE_BENCH=""; }
}

# A cheap content hash of the decks, so a changed deck gets a fresh bed.
deck_hash() { cat "$DECKS/bed_settle.lmp" "$DECKS/materials.lmp" "$DECKS/box_walls.lmp" | cksum | cut -d' ' -f1; }

lig() { # lig RANKS LOG ARGS... : run LIGGGHTS on RANKS MPI ranks from $WORK/decks
  local np=$1 log=$2; shift 2
  local pin bind=""
  pin=$(pin_for "$np")
  [[ -n $pin ]] && bind="--bind-to none"  # keep the taskset mask
  # shellcheck disable=SC2086
  (cd "$WORK/decks" && $pin "$MPIRUN" --allow-run-as-root -np "$np" $bind ${MPIRUN_FLAGS:-} \
      "$LIGGGHTS" -echo none -log "$log" "$@") >"$log.screen" 2>&1
}

settle_bed() { # settle_bed N LX LY -> prints the restart path
  local n=$1 lx=$2 ly=$3
  local rst="$WORK/bed_N${n}_${lx}x${ly}_$(deck_hash).restart"
  if [[ ! -s $rst ]]; then
    echo "== settling a bed of N=$n in ${lx} x ${ly} m on $SETTLE_RANKS rank(s) (once; cached as $rst)" >&2
    local t0=$SECONDS
    lig "$SETTLE_RANKS" "$WORK/settle_N$n.log" -in bed_settle.lmp -var N "$n" -var LX "$lx" -var LY "$ly" \
        -var RESTART "$rst.tmp" \
      || { grep -h ERROR "$WORK/settle_N$n.log"* >&2 || true; die "LIGGGHTS settle failed (log: $WORK/settle_N$n.log)"; }
    mv "$rst.tmp" "$rst"
    local got
    got=$(sed -n 's/^SETTLED atoms=\([0-9]*\).*/\1/p' "$WORK/settle_N$n.log" | tail -1)
    echo "   settled in $((SECONDS - t0)) s wall, $got particles" >&2
    [[ $got == "$n" ]] || echo "   WARNING: LIGGGHTS inserted $got of $n particles" >&2
  fi
  echo "$rst"
}

# Prints "particle_steps_per_s atoms" of the timed (last) run in a LIGGGHTS log.
loop_rate() {
  awk '/^Loop time of/ { t = $4; s = $9; n = $12 }
       END { if (t > 0) printf "%.4e %d\n", s * n / t, n; else exit 1 }' "$1"
}

liggghts_rate() { # liggghts_rate N RANKS LX LY RESTART ROUND
  local n=$1 np=$2 lx=$3 ly=$4 rst=$5 log="$WORK/bench_N$1_np$2_r$6.log"
  lig "$np" "$log" -in bed_bench.lmp -var LX "$lx" -var LY "$ly" -var RESTART "$rst" \
      -var NSTEPS "$STEPS" -var NWARM "$WARMUP" \
    || { grep -h ERROR "$log"* >&2 || true; echo "n/a"; return; }
  loop_rate "$log" | cut -d' ' -f1
}

ours_rate() { # ours_rate N THREADS ROUND [BINARY TAG]: ours, or the binary given
  local n=$1 t=$2 bin=${4:-$CORE_BENCH} tag=${5:-}
  local log="$WORK/core_bench${tag}_N$1_t$2_r$3.log"
  [[ -n $bin ]] || { echo "n/a"; return; }
  local CORE_BENCH=$bin CORE_BENCH_HELP=$CORE_BENCH_HELP
  [[ -z $tag ]] || CORE_BENCH_HELP=$("$bin" --help 2>&1 || true)
  local -a args=(--n "$n" --threads "$t" --steps "$STEPS")
  # optional flags, passed only when this core_bench offers them
  grep -q -- '--warmup' <<< "$CORE_BENCH_HELP" && args+=(--warmup "$WARMUP")
  grep -q -- '--cache' <<< "$CORE_BENCH_HELP" \
    && args+=(--cache "$WORK/core_bed_N${n}_$(cksum < "$CORE_BENCH" | cut -d' ' -f1).chk")
  local pin
  pin=$(pin_for "$t")
  # shellcheck disable=SC2086
  if ! OMP_NUM_THREADS=$t $pin "$CORE_BENCH" "${args[@]}" >"$log" 2>&1; then
    echo "   core_bench failed (log: $log)" >&2; echo "n/a"; return
  fi
  local v
  v=$(grep -o 'particle_steps_per_s=[^ ]*' "$log" | tail -1 | cut -d= -f2)
  [[ -n $v ]] || { echo "   no particle_steps_per_s line in $log" >&2; echo "n/a"; return; }
  echo "$v"
}

mkdir -p "$WORK/decks"
cp "$DECKS"/*.lmp "$WORK/decks/"
[[ -n ${CORE_BENCH:-} ]] && CORE_BENCH_USER=1
CORE_BENCH=${CORE_BENCH:-$ROOT/build/core/core_bench}
[[ $RUN_LIGGGHTS == 1 ]] && ensure_liggghts
if [[ $RUN_OURS == 1 ]]; then ensure_core_bench; else CORE_BENCH=""; OURS_MISSING="--liggghts-only"; fi
[[ -z $OURS_MISSING ]] || echo "== core_bench not run: $OURS_MISSING" >&2
CORE_BENCH_HELP=""
[[ -n $CORE_BENCH ]] && CORE_BENCH_HELP=$("$CORE_BENCH" --help 2>&1 || true)
[[ -z $BASELINE || -x $BASELINE ]] || die "--baseline $BASELINE is not an executable"

STAMP=$(date -u +%Y-%m-%dT%H:%M:%SZ)
RESULTS="$WORK/results_$(date -u +%Y%m%dT%H%M%SZ).txt"
rows=()
for n in "${SIZES[@]}"; do
  read -r lx ly < <(box_for "$n")
  rst=""
  [[ $RUN_LIGGGHTS == 1 ]] && rst=$(settle_bed "$n" "$lx" "$ly")
  for c in "${CORES[@]}"; do
    lrs=(); ors=(); brs=()
    for ((round = 1; round <= REPEAT; ++round)); do
      lr="n/a"; or="n/a"
      if [[ $RUN_LIGGGHTS == 1 ]]; then
        echo "== LIGGGHTS N=$n on $c rank(s): $WARMUP + $STEPS steps (round $round of $REPEAT)" >&2
        lr=$(liggghts_rate "$n" "$c" "$lx" "$ly" "$rst" "$round")
      fi
      if [[ -n $CORE_BENCH ]]; then
        echo "== core_bench N=$n on $c thread(s): $STEPS timed steps (round $round of $REPEAT)" >&2
        or=$(ours_rate "$n" "$c" "$round")
        [[ $or != n/a ]] || OURS_MISSING="core_bench failed at N=$n, $c thread(s)"
      fi
      if [[ -n $BASELINE ]]; then
        echo "== baseline core_bench N=$n on $c thread(s): $STEPS timed steps (round $round of $REPEAT)" >&2
        brs+=("$(ours_rate "$n" "$c" "$round" "$BASELINE" _baseline)")
      fi
      lrs+=("$lr"); ors+=("$or")
    done
    lr=$(median "${lrs[@]}"); or=$(median "${ors[@]}")
    ratio=$(awk -v a="$or" -v b="$lr" 'BEGIN { if (a + 0 > 0 && b + 0 > 0) printf "%.2f", a / b; else print "n/a" }')
    row=$(printf '%8s %6s %16s %16s %8s' "$n" "$c" "$lr" "$or" "$ratio")
    if ((REPEAT > 1)); then
      range=$(paste -d' ' <(printf '%s\n' "${ors[@]}") <(printf '%s\n' "${lrs[@]}") \
        | awk '$1 + 0 > 0 && $2 + 0 > 0 { r = $1 / $2; if (!k++ || r < lo) lo = r; if (r > hi) hi = r }
               END { if (k) printf "%.2f-%.2f", lo, hi; else print "n/a" }')
      row+=$(printf ' %12s' "$range")
    fi
    if [[ -n $BASELINE ]]; then
      br=$(median "${brs[@]}")
      row+=$(printf ' %16s %8s' "$br" "$(awk -v a="$or" -v b="$br" 'BEGIN { if (a + 0 > 0 && b + 0 > 0) printf "%.3f", a / b; else print "n/a" }')")
    fi
    rows+=("$row")
  done
done

{
  echo "# vs_liggghts $STAMP on $(hostname) ($(nproc) cores): timed $STEPS steps after $WARMUP warm-up; one-core runs pinned to CPU $PIN_CPU"
  echo "# particle-steps/s; ratio = ours / LIGGGHTS (above 1: ours is faster); cores = MPI ranks / OpenMP threads"
  [[ -z $BASELINE ]] || echo "# baseline: $BASELINE, run right after ours in every round; ours/base = the medians' ratio"
  header=$(printf '%8s %6s %16s %16s %8s' N cores LIGGGHTS ours ratio)
  if ((REPEAT > 1)); then
    echo "# $REPEAT rounds: the medians of each program's figures, their ratio, and the range of the rounds' ratios"
    header+=$(printf ' %12s' "round ratios")
  fi
  [[ -z $BASELINE ]] || header+=$(printf ' %16s %8s' baseline ours/base)
  echo "$header"
  printf '%s\n' "${rows[@]}"
  [[ -z $OURS_MISSING ]] || echo "# ours: not run ($OURS_MISSING)"
} | tee "$RESULTS"
echo "(logs and this table: $WORK)" >&2
[[ -z $OURS_MISSING || $RUN_OURS == 0 ]] || exit 3
