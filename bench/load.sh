#!/usr/bin/env bash
# Measures wheelgrid under load against its baselines, with release builds, on loopback.
# Usage: bash bench/load.sh [DEVICES] [HZ] [SECONDS]   (defaults 1000 10 20)
# Prints the load tool's report for: DEVICES bridges at HZ; the ingest ceiling (100
# bridges as fast as acks allow) with the echo and SQLite baselines; and a ten-hour job
# (360,000 samples from one bridge) recomputed through the API.
set -euo pipefail
cd "$(dirname "$0")/.."
devices=${1:-1000}
hz=${2:-10}
seconds=${3:-20}
ulimit -n 65536 2>/dev/null || ulimit -n "$(ulimit -Hn)"
cargo build --release --locked -p wheelgrid-server -p wheelgrid-bridge
dir=$(mktemp -d)
token=bench-$(date +%s)

serve() {
  WHEELGRID_BOOTSTRAP_TOKEN=$token WHEELGRID_LISTEN=127.0.0.1:0 WHEELGRID_LOG=warn \
    WHEELGRID_DATABASE_URL="sqlite://$dir/$1.db" ./target/release/wheelgrid serve >"$dir/$1.out" 2>"$dir/$1.err" &
  pid=$!
  for _ in $(seq 100); do
    url=$(grep -o 'http://[0-9.:]*' "$dir/$1.out" 2>/dev/null || true)
    [ -n "$url" ] && break
    sleep 0.1
  done
}

load() {
  WHEELGRID_TOKEN=$token ./target/release/wheelgrid-bridge --server "$url" load --server-pid "$pid" "$@"
}

echo "== $devices bridges at $hz Hz for $seconds s"
serve fleet
load --devices "$devices" --hz "$hz" --duration "$seconds"
kill "$pid"; wait "$pid" 2>/dev/null || true

echo "== ingest ceiling: 100 bridges, as fast as acks allow, with baselines"
serve ceiling
load --devices 100 --hz 0 --duration 10 --baselines
kill "$pid"; wait "$pid" 2>/dev/null || true

echo "== a ten-hour job: one bridge streams 360,000 samples, then the job is recomputed"
serve recompute
load --devices 1 --hz 0 --duration "${RECOMPUTE_SECONDS:-60}" --recompute
kill "$pid"; wait "$pid" 2>/dev/null || true
rm -rf "$dir"
