# Sourced by the end-to-end scripts. Makes a work folder ($work, removed at exit) and
# start_demd BINARY [ARGS...] starts demd there on a free loopback port (its database
# $work/jobs.db, its log $work/demd.log), waits until it listens and exports DEM_SERVER;
# it is killed at exit.
work=$(mktemp -d)
cleanup() {
  [ -n "${pid:-}" ] && kill -9 "$pid" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
start_demd() {
  local bin=$1
  shift
  "$bin" --db "$work/jobs.db" --listen 127.0.0.1:0 --insecure "$@" 2>"$work/demd.log" &
  pid=$!
  for _ in $(seq 100); do grep -q "listening on" "$work/demd.log" && break; sleep 0.1; done
  port=$(sed -n 's/.*(port \([0-9]*\)).*/\1/p' "$work/demd.log" | head -1)
  [ -n "$port" ] || { cat "$work/demd.log"; exit 1; }
  export DEM_SERVER=127.0.0.1:$port
}
