#!/usr/bin/env bash
# Measures wheelgrid under load against its baselines, with release builds, on loopback.
# Usage: bash bench/load.sh [DEVICES] [HZ] [SECONDS]   (defaults 1000 10 20)
# Prints wheelgrid-load's report for: DEVICES bridges at HZ; the ingest ceiling (200
# bridges as fast as acks allow) with the echo and storage baselines; bridges at 10 Hz
# alone and beside heavy office work (three rounds of each, OFFICE_ROUNDS); a ten-hour
# job (360,000 samples) recomputed through the API; the real bridge's own command
# latency (read to sink) with the server idle, under that office load, and the link
# down; and a finished 400 ha job's pages opened in headless Chromium (needs
# tests/browser's node_modules, as the browser test does). Each part runs on a server
# of its own with a fresh database.
#
# The ceiling runs again without and with the log's chain, CHAIN_PAIRS times in turn (3),
# and prints each pair's cost (in the ceiling and in the server's CPU time a message) and
# their medians.
#
# WHEELGRID_BENCH_DATABASES="sqlite postgres" runs the first three parts on each in turn,
# in the same run: PostgreSQL on a throwaway cluster of tests/postgres/throwaway.sh with
# fsync on, on this machine (so it shares the two cores with the server and the load);
# on PostgreSQL it then runs the fleet and the ceiling again on three servers on one
# database, the bridges spread over them (on the same cores too).
set -euo pipefail
cd "$(dirname "$0")/.."
devices=${1:-1000}
hz=${2:-10}
seconds=${3:-20}
ulimit -n 65536 2>/dev/null || ulimit -n "$(ulimit -Hn)"
cargo build --release --locked -p wheelgrid-server -p wheelgrid-bench -p wheelgrid-bridge
dir=$(mktemp -d)
pg_dir=$(mktemp -d)
trap 'if [ -n "${pg:-}" ]; then bash tests/postgres/throwaway.sh stop "$pg_dir"; fi; rm -rf "$dir" "$pg_dir"' EXIT
token=bench-$(date +%s)-0123456789abcdef0123456789
databases=${WHEELGRID_BENCH_DATABASES:-sqlite}
case " $databases " in
  *" postgres "*) pg=$(THROWAWAY_FSYNC=on bash tests/postgres/throwaway.sh start "$pg_dir") ;;
esac

# The URL of a fresh database called $1 on $database.
database_url() {
  if [ "$database" = postgres ]; then
    psql -q "$pg/postgres" -c "CREATE DATABASE $1" >/dev/null
    echo "$pg/$1"
  else
    echo "sqlite://$dir/$1.db"
  fi
}

# A server on the database $2 (a fresh one called $1 when not given), as $1: its
# address in $url, its process in $pid.
serve() {
  local db_url=${2:-}
  [ -n "$db_url" ] || db_url=$(database_url "$1")
  # Every bridge of the load connects from 127.0.0.1: one address, not one farm's share.
  WHEELGRID_BOOTSTRAP_TOKEN=$token WHEELGRID_LISTEN=127.0.0.1:0 WHEELGRID_LOG=warn \
    WHEELGRID_CONNECTIONS_PER_ADDRESS=100000 \
    WHEELGRID_DATABASE_URL="$db_url" ./target/release/wheelgrid serve >"$dir/$1.out" 2>"$dir/$1.err" &
  pid=$!
  for _ in $(seq 100); do
    url=$(grep -o 'http://[0-9.:]*' "$dir/$1.out" 2>/dev/null || true)
    [ -n "$url" ] && break
    sleep 0.1
  done
}

# Three servers on one fresh PostgreSQL database called $1: their addresses,
# comma-separated, in $urls, their processes in $pids.
serve_three() {
  local db_url
  db_url=$(database_url "$1")
  urls=""; pids=""
  for name in a b c; do
    serve "$1_$name" "$db_url"
    urls="${urls:+$urls,}$url"; pids="$pids $pid"
  done
}

load() {
  WHEELGRID_TOKEN=$token ./target/release/wheelgrid-load --server "$url" --server-pid "$pid" "$@"
}

# The rate the ceiling run $1 ("without" or "with" the chain) reached, in msg/s.
rate() {
  grep -o '= [0-9]* msg/s' "$dir/chain_$1.txt" | head -1 | tr -dc 0-9
}

# The server's CPU time a message acked in the ceiling run $1, in microseconds.
cpu() {
  grep -o '[0-9.]* us a message' "$dir/chain_$1.txt" | head -1 | tr -dc 0-9.
}

# The median of the numbers given.
median() {
  printf '%s\n' "$@" | sort -g | awk '{ v[NR] = $1 } END { print (NR % 2 ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2) }'
}

stop() {
  kill "$pid"; wait "$pid" 2>/dev/null || true
}

for database in $databases; do
  echo "== $database: $devices bridges at $hz Hz for $seconds s"
  serve "fleet_$database"
  load fleet --devices "$devices" --hz "$hz" --duration "$seconds"
  stop

  echo "== $database: ingest ceiling: 200 bridges, as fast as acks allow, with baselines"
  serve "ceiling_$database"
  load fleet --devices 200 --hz 0 --duration 10 --baselines
  stop

  # What the chain costs the ingest path: the same ceiling on a server storing the log
  # without it (a benchmark's switch only), then with it, CHAIN_PAIRS times in turn (3),
  # so drift shows and no one pair decides; each pair's cost, and their median.
  costs=""; mores=""
  for pair in $(seq "${CHAIN_PAIRS:-3}"); do
    for chain in without with; do
      echo "== $database: ingest ceiling $chain the log's chain (pair $pair)"
      if [ "$chain" = without ]; then
        WHEELGRID_UNCHAINED_LOG=true serve "ceiling_${chain}_${pair}_$database"
      else
        serve "ceiling_${chain}_${pair}_$database"
      fi
      load fleet --devices 200 --hz 0 --duration 10 | tee "$dir/chain_$chain.txt"
      stop
    done
    cost=$(awk -v a="$(rate without)" -v b="$(rate with)" 'BEGIN { printf "%.1f", 100 * (1 - b / a) }')
    more=$(awk -v a="$(cpu without)" -v b="$(cpu with)" 'BEGIN { printf "%.1f", 100 * (b / a - 1) }')
    echo "the chain's price, pair $pair: $(rate without) msg/s without, $(rate with) with: $cost %;" \
      "the server's CPU a message $(cpu without) us without, $(cpu with) with: $more % more"
    costs="$costs $cost"; mores="$mores $more"
  done
  echo "the chain's price on $database, median of the pairs: $(median $costs) % of the ceiling," \
    "$(median $mores) % more CPU a message"

  echo "== $database: office work beside bridges at 10 Hz"
  serve "office_$database"
  load office --bridges "${OFFICE_BRIDGES:-10}" --duration "$seconds" --rounds "${OFFICE_ROUNDS:-3}"
  stop

  if [ "$database" = postgres ]; then
    echo "== postgres, three servers: $devices bridges at $hz Hz for $seconds s, spread over them"
    serve_three three_fleet
    WHEELGRID_TOKEN=$token ./target/release/wheelgrid-load --server "$urls" \
      fleet --devices "$devices" --hz "$hz" --duration "$seconds"
    kill $pids; wait $pids 2>/dev/null || true

    echo "== postgres, three servers: ingest ceiling, 200 bridges spread over them"
    serve_three three_ceiling
    WHEELGRID_TOKEN=$token ./target/release/wheelgrid-load --server "$urls" \
      fleet --devices 200 --hz 0 --duration 10
    kill $pids; wait $pids 2>/dev/null || true
  fi
done

echo "== the bridge's own command latency: the server idle, under office load, the link down"
database=sqlite
serve edge
load edge --duration "${EDGE_SECONDS:-30}"
stop

echo "== a ten-hour job recomputed through the API"
./target/release/wheelgrid-load recompute --samples 360000

echo "== a finished 400 ha job's field page, live map and report opened in headless Chromium"
./target/release/wheelgrid-load pages --repeats 5
