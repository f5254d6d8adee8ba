#!/usr/bin/env bash
# `demctl plot` end to end: a sweep on demd (fake executor), its plot written as HTML, and
# the page rendered by a real headless browser (Debian's chromium): the DOM it built must
# hold the plot's points and the screenshot must not be blank.
# Usage: plot_in_browser.sh DEMD_FAKE DEMCTL
set -euo pipefail
demd=$1
demctl=$2
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then
  echo "SKIPPED: no chromium (deploy/packages.txt lists it)"
  exit 77
fi
. "$(dirname "$0")/start_demd.sh"
start_demd "$demd" --workers 2 --fake-wall-per-sim-second 0.1

"$demctl" sweep short_feeder --preset test --set sim_time=0.5 --vary rps=0.4,0.6,0.8 --vary adhesion_force=0,1e-6 \
  --replicates 2 --wait >/dev/null 2>&1
"$demctl" plot --sweep 1 --x rps --y feed_rate_g_s --out "$work/plot.html"
# HOME in the work folder: the browser writes its profile there, not in the runner's home.
HOME=$work timeout 60 "$browser" --headless --no-sandbox --disable-gpu --dump-dom "file://$work/plot.html" \
  >"$work/dom.html" 2>"$work/browser.log" || { cat "$work/browser.log"; exit 1; }
points=$(grep -o 'class="point"' "$work/dom.html" | wc -l)
[ "$points" = 6 ] || { echo "FAIL: the rendered page has $points points, not 6"; exit 1; }
grep -q "feed_rate_g_s against rps" "$work/dom.html" || { echo "FAIL: no title in the rendered page"; exit 1; }
HOME=$work timeout 60 "$browser" --headless --no-sandbox --disable-gpu --window-size=760,560 \
  --screenshot="$work/plot.png" "file://$work/plot.html" >/dev/null 2>&1
size=$(stat -c %s "$work/plot.png")
[ "$size" -gt 10000 ] || { echo "FAIL: screenshot of $size bytes (blank?)"; exit 1; }
echo "PASS: chromium rendered the plot ($points points, screenshot $size bytes)"
