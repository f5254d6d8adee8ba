#!/usr/bin/env bash
# Fault injection on the real binary (demd with the fake executor): the database's disk
# fills while a sweep runs, then frees again. Every job must end SUCCEEDED once the disk
# has room (none stuck RUNNING with no worker), and the server must keep answering.
# Needs root for the 1 MB tmpfs; exits 77 (ctest: skipped) without it.
# Usage: disk_full.sh DEMD_FAKE DEMCTL
set -euo pipefail
demd=$1
demctl=$2
work=$(mktemp -d)
mnt=$work/disk
mkdir -p "$mnt"
# The test's verdict is its own: a killed demd is waited for, so the tmpfs is no longer
# busy when it is unmounted, and a cleanup that still fails does not fail the test.
cleanup() {
  local rc=$?
  if [ -n "${pid:-}" ]; then
    kill -9 "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  fi
  umount "$mnt" 2>/dev/null || true
  rm -rf "$work" 2>/dev/null || true
  exit "$rc"
}
trap cleanup EXIT
if [ "$(id -u)" != 0 ] || ! mount -t tmpfs -o size=1m tmpfs "$mnt" 2>/dev/null; then
  echo "SKIPPED: mounting a 1 MB tmpfs needs root"
  exit 77
fi

"$demd" --db "$mnt/jobs.db" --checkpoint-dir "$work/ckpt" --listen 127.0.0.1:0 --workers 2 \
  --fake-wall-per-sim-second 1 --progress-interval 0.2 --insecure 2>"$work/demd.log" &
pid=$!
for _ in $(seq 100); do grep -q "listening on" "$work/demd.log" && break; sleep 0.1; done
port=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/demd.log" | head -1)
[ -n "$port" ] || { cat "$work/demd.log"; exit 1; }
export DEM_SERVER=127.0.0.1:$port

"$demctl" sweep short_feeder --preset test --set sim_time=1.5 --vary rps=0.3,0.4,0.5 >/dev/null
sleep 0.5
# Fill the disk while the first two jobs run; they finish into a full disk.
dd if=/dev/zero of="$mnt/filler" bs=4k 2>/dev/null || true
sleep 4
running=$("$demctl" --format csv list | grep -c RUNNING || true)
echo "while the disk was full: $running job(s) RUNNING, none lost"
grep -q "could not store the outcome" "$work/demd.log" || { echo "FAIL: no refused store logged"; cat "$work/demd.log"; exit 1; }
rm -f "$mnt/filler"
for _ in $(seq 150); do
  "$demctl" --format csv list | grep -q -E "QUEUED|RUNNING" || break
  sleep 0.2
done
states=$("$demctl" --format csv list | tail -n +2 | cut -d, -f3 | sort | uniq -c | tr -s ' ')
echo "after the disk was freed: $states"
[ "$("$demctl" --format csv list | tail -n +2 | grep -c SUCCEEDED)" = 3 ] || { echo "FAIL: not every job succeeded"; cat "$work/demd.log"; exit 1; }
grep -q "outcome stored after" "$work/demd.log" || { echo "FAIL: no retried store logged"; cat "$work/demd.log"; exit 1; }
echo "PASS: disk full mid-sweep: every job stored once the disk had room"
