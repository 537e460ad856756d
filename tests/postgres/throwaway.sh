#!/usr/bin/env bash
# A throwaway PostgreSQL for the tests: a new cluster (Debian's `postgresql` package:
# initdb and pg_ctl) in a temporary folder, on a free port of 127.0.0.1, run as an
# unprivileged user (the package's `postgres` user when this runs as root).
#
#   dir=$(mktemp -d)                                    # a folder others may enter
#   url=$(bash tests/postgres/throwaway.sh start "$dir") # prints postgres://wheelgrid@127.0.0.1:PORT
#   bash tests/postgres/throwaway.sh stop "$dir"        # stops it and removes the folder
#
# The tests take the URL from WHEELGRID_TEST_POSTGRES and create a database of their own
# on it for each server they start. fsync is off: a test kills wheelgrid, never
# PostgreSQL, and the cluster is thrown away after the run. THROWAWAY_FSYNC=on keeps it on
# (bench/load.sh, whose figures must count what a real commit costs).
set -euo pipefail

bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)
if [ -z "$bin" ] || [ ! -x "$bin/initdb" ]; then
  echo "PostgreSQL's server is not installed: apt-get install postgresql" >&2
  exit 1
fi

as_owner() {
  if [ "$(id -u)" = 0 ]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

case "${1:-}" in
  start)
    dir=$2
    mkdir -p "$dir"
    if [ "$(id -u)" = 0 ]; then chown postgres "$dir"; fi
    port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    as_owner "$bin/initdb" --pgdata="$dir/data" --username=wheelgrid --auth=trust \
      --encoding=UTF8 --no-locale --no-sync >"$dir/initdb.log" 2>&1 ||
      { cat "$dir/initdb.log" >&2; exit 1; }
    as_owner "$bin/pg_ctl" --pgdata="$dir/data" --log="$dir/server.log" --wait --silent \
      -o "-c listen_addresses=127.0.0.1 -p $port -k $dir -c fsync=${THROWAWAY_FSYNC:-off} -c max_connections=400" \
      start >&2 || { cat "$dir/server.log" >&2; exit 1; }
    echo "postgres://wheelgrid@127.0.0.1:$port"
    ;;
  stop)
    dir=$2
    if [ -d "$dir/data" ]; then
      as_owner "$bin/pg_ctl" --pgdata="$dir/data" --mode=immediate --wait --silent stop >&2 || true
    fi
    rm -rf "$dir"
    ;;
  *)
    echo "usage: $0 start DIR | stop DIR" >&2
    exit 2
    ;;
esac
