#!/usr/bin/env bash
# The worked examples of docs/examples/loop_adhesion_emulator_quick/README.md: datasets
# with a measured grain adhesion (adhesion_force_n) made from the shipped emulator of
# `quick` (a reduced model of the DEM: seconds, no DEM run), then the loop on the same
# emulator; --confirm runs the chosen model on the DEM. Needs a demd with the emulator
# imported (data/emulators/README.md).
# Usage: make.sh p25|p20|mu [--confirm]   (CONFIRM_RUNS=N: the DEM runs of --confirm, 10 unless set)
set -euo pipefail
case="${1:?usage: make.sh p25|p20|mu [--confirm]}"
confirm="${2:-}"
common=(--emulator quick --moisture 4,8,12,16,20 --adhesion 4:1e-7,20:1.2e-6)
full=(--observables repose_angle_deg,bulk_density_kg_m3,alpha_short)
case "$case" in
  p25) name=adh_p25; synth=("${full[@]}" --measure-adhesion 2.5 --seed 3) ;;   # grains between area and volume
  p20) name=adh_p20; synth=("${full[@]}" --measure-adhesion 2 --seed 4) ;;     # the model as built (area)
  mu) name=adh_mu; synth=(--observables repose_angle_deg --measure-adhesion 2 # one heap a level, a hidden
        --term rolling_friction=0.2 --seed 5) ;;                              # rolling resistance
  *) echo "make.sh: unknown case '$case' (p25, p20 or mu)" >&2; exit 2 ;;
esac
if ! demctl dataset "$name" > /dev/null 2>&1; then
  demctl synth --out "$name.csv" --truth "${name}_truth.json" "${common[@]}" "${synth[@]}" --import "$name"
fi
loop=(--emulator quick --json "$name.report.json" --text "$name.report.txt")
[[ "$confirm" == --confirm ]] && loop+=(--confirm --confirm-runs "${CONFIRM_RUNS:-10}")
demctl --timeout 60000 loop "$name" "${loop[@]}"
