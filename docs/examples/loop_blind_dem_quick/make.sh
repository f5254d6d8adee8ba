#!/usr/bin/env bash
# Datasets made by the DEM at `quick` BEFORE the decision rule that judges them was fixed
# (docs/examples/loop_blind_dem_quick/README.md): the lab's design (5 moisture levels, angle,
# porosity and the short feeder's alpha, each point the mean of 2 seeds, the lab's noise on
# top); the truth goes to its own file. Needs a demd with the emulator imported
# (data/emulators/README.md); stored runs are reused, so a rerun continues where it stopped.
# Usage: make.sh data CASE      make (and store) the dataset only
#        make.sh loop CASE [--confirm]   decide on it with the shipped emulator
# Cases: n1 n2 n3 n4 (nothing hidden: four powders' adhesion maps and seeds), h1 (a hidden
# friction_pp 0.5), o1 (n1's runs, the feeder delivering 0.8x at every level: no candidate
# has it; 0 runs of its own).
set -euo pipefail
what="${1:?usage: make.sh data|loop CASE [--confirm]}"
case="${2:?usage: make.sh data|loop CASE [--confirm]}"
confirm="${3:-}"
common=(--preset quick --moisture 4,8,12,16,20 --observables repose_angle_deg,porosity,alpha_short --replicates 2)
case "$case" in
  n1) name=bl_n1_null; synth=(--seed 31) ;;
  n2) name=bl_n2_null; synth=(--seed 32 --adhesion 4:5e-8,20:2e-6) ;;
  n3) name=bl_n3_null; synth=(--seed 33 --adhesion 4:1e-8,20:5e-7) ;;
  n4) name=bl_n4_null; synth=(--seed 34 --adhesion 4:3e-8,12:3e-7,20:6e-7) ;;
  h1) name=bl_h1_friction; synth=(--seed 35 --term friction_pp=0.5) ;;
  o1) name=bl_o1_feeder; synth=(--seed 31 --distort alpha_short:scale:0.8) ;;
  *) echo "make.sh: unknown case '$case' (n1, n2, n3, n4, h1 or o1)" >&2; exit 2 ;;
esac
if [[ "$what" == data ]]; then
  demctl dataset "$name" > /dev/null 2>&1 && { echo "$name: stored already"; exit 0; }
  demctl --timeout 60000 synth --out "$name.csv" --truth "${name}_truth.json" "${common[@]}" "${synth[@]}" \
    --import "$name"
  exit 0
fi
[[ "$what" == loop ]] || { echo "make.sh: data or loop, not '$what'" >&2; exit 2; }
loop=(--emulator quick --json "$name.report.json" --text "$name.report.txt")
[[ "$confirm" == --confirm ]] && loop+=(--confirm --confirm-runs "${CONFIRM_RUNS:-10}")
demctl --timeout 60000 loop "$name" "${loop[@]}"
