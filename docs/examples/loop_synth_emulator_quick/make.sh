#!/usr/bin/env bash
# The worked examples of docs/examples/loop_synth_emulator_quick/README.md: datasets made
# with the DEM at `quick` (two seeds per point, the lab's measurement noise), then the
# loop on the shipped emulator, the chosen model confirmed on the DEM.
# Needs a demd with the emulator imported (data/emulators/README.md); stored runs are
# reused, so rerunning it after a stop continues where it stopped.
# Usage: make.sh c|d|a|b|e [--confirm]   (CONFIRM_RUNS=N: the DEM runs of --confirm, 10 unless set)
set -euo pipefail
case="${1:?usage: make.sh c|d|a|b|e [--confirm]}"
confirm="${2:-}"
common=(--preset quick --moisture 4,8,12,16,20 --observables repose_angle_deg,porosity,alpha_short --replicates 2)
case "$case" in
  c) name=ex_c_null; synth=(--seed 13) ;;                                        # nothing hidden
  d) name=ex_d_bump; synth=(--seed 13 --distort alpha_short:moisture_bump:0.3) ;;  # outside every candidate
  a) name=ex_a_rolling; synth=(--seed 11 --term rolling_friction=0.2) ;;          # hidden rolling resistance
  b) name=ex_b_wall; synth=(--seed 12                                             # wall adhesion, its own law
       --term wall_adhesion_force=4:2e-7,8:3.557e-7,12:6.325e-7,16:1.125e-6,20:2e-6) ;;
  e) name=ex_e_cdt; synth=(--seed 14 --term rolling_friction=0.2                  # rolling resistance of another
       --option rolling_model=cdt) ;;                                             # law (CDT) than the emulator's
  *) echo "make.sh: unknown case '$case' (c, d, a, b or e)" >&2; exit 2 ;;
esac
# The dataset is made and stored once; a rerun (say with --confirm) decides on the stored one.
if ! demctl dataset "$name" > /dev/null 2>&1; then
  demctl --timeout 60000 synth --out "$name.csv" --truth "${name}_truth.json" "${common[@]}" "${synth[@]}" \
    --import "$name"
fi
loop=(--emulator quick --json "$name.report.json" --text "$name.report.txt")
[[ "$confirm" == --confirm ]] && loop+=(--confirm --confirm-runs "${CONFIRM_RUNS:-10}")
demctl --timeout 60000 loop "$name" "${loop[@]}"
