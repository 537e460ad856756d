#!/usr/bin/env bash
# Fuzzes the REST API against its own OpenAPI document with Schemathesis, as an outside
# reviewer does: every operation, generated requests valid and not, every check
# (server errors, status codes and bodies the document does not list, valid requests
# refused, invalid ones taken, deleted resources still there).
# Usage: bash tests/fuzz/schemathesis.sh [SECONDS]   (default 300; needs pip)
# Starts a debug server on a fresh SQLite file on loopback, with a bootstrap token as
# the administrator's credential, and prints Schemathesis' report. Not part of CI: its
# run is long and its findings are read, not asserted (docs/api.md, "Checked against
# the document").
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-300}
command -v st >/dev/null || pip install --break-system-packages -q schemathesis
cargo build -q -p wheelgrid-server
dir=$(mktemp -d)
trap 'kill "$pid" 2>/dev/null || true; rm -rf "$dir"' EXIT
token=fuzz-$(date +%s)-0123456789abcdef0123456789
WHEELGRID_BOOTSTRAP_TOKEN=$token WHEELGRID_LISTEN=127.0.0.1:0 WHEELGRID_LOG=error \
  WHEELGRID_DATABASE_URL="sqlite://$dir/fuzz.db" ./target/debug/wheelgrid serve >"$dir/out" 2>"$dir/err" &
pid=$!
for _ in $(seq 100); do
  url=$(grep -o 'http://[0-9.:]*' "$dir/out" 2>/dev/null || true)
  [ -n "$url" ] && break
  sleep 0.1
done
st run "$url/api/v1/openapi.json" -H "Authorization: Bearer $token" \
  --checks all --max-examples 10 --workers 2 --max-time "$seconds" ${WHEELGRID_FUZZ_SEED:+--seed "$WHEELGRID_FUZZ_SEED"} || true
