#!/usr/bin/env bash
# Snapshots through the service, end to end: a test-preset short feeder submitted to the
# real demd with --snapshots, its files fetched by `demctl files`, a transfer broken
# half way and resumed, and the series read back by VTK's own XML reader (Debian's
# python3-vtk9): particles with their arrays, the fixed walls, the screw turning.
# Usage: snapshots_in_vtk.sh DEMD DEMCTL READER.py
set -euo pipefail
demd=$1
demctl=$2
reader=$3
# Debian's python3-vtk9 goes with the system python, whatever python3 is first on PATH.
py=/usr/bin/python3
[ -x "$py" ] || py=python3
if ! "$py" -c 'import vtkmodules.vtkIOXML' 2>/dev/null; then
  echo "SKIPPED: no VTK for python3 (deploy/packages.txt lists python3-vtk9)"
  exit 77
fi
. "$(dirname "$0")/start_demd.sh"
start_demd "$demd" --workers 1 --threads-per-job 1

# Too many snapshots are refused before the job runs, naming the field.
if "$demctl" submit short_feeder --preset test --snapshots 1e-6 >"$work/refused.txt" 2>&1; then
  echo "FAIL: a million snapshots were accepted"; exit 1
fi
grep -q "snapshots.every_s" "$work/refused.txt" || { cat "$work/refused.txt"; exit 1; }

job=$("$demctl" submit short_feeder --preset test --set sim_time=0.1 --snapshots 0.02)
"$demctl" watch "$job" >/dev/null 2>&1 || true
state=$("$demctl" show "$job" --format json | python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])')
[ "$state" = "JOB_STATE_SUCCEEDED" ] || { echo "FAIL: job $job is $state"; cat "$work/demd.log"; exit 1; }

"$demctl" files "$job" --list >"$work/list.txt"
"$demctl" files "$job" --out "$work/a" 2>"$work/fetch.log" || { cat "$work/fetch.log"; exit 1; }
# A transfer broken half way: the largest file cut in two, another one gone; the same
# command fetches only what is missing and ends with the same bytes.
big=$(ls -S "$work/a"/particles_*.vtp | head -1)
cp "$big" "$work/whole.vtp"
truncate -s $(( $(stat -c %s "$big") / 2 )) "$big"
rm "$work/a/walls_fixed.vtp"
"$demctl" files "$job" --out "$work/a" 2>"$work/resume.log" || { cat "$work/resume.log"; exit 1; }
cmp "$big" "$work/whole.vtp" || { echo "FAIL: the resumed file differs"; exit 1; }
grep -q "already there" "$work/resume.log" || { cat "$work/resume.log"; exit 1; }
# Names outside the job's own files are refused.
if "$demctl" files 999 --out "$work/none" >/dev/null 2>&1; then echo "FAIL: job 999 has files"; exit 1; fi

"$py" "$reader" "$work/a/snapshots.pvd"
