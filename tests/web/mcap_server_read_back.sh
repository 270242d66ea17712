#!/usr/bin/env bash
# The MCAP and CSV that `armop serve` serves for a run (GET /api/runs/{id}/log.mcap, log.csv), read
# back by @mcap/core against each other (mcap_read_back.test.mjs): the downloads, not only the
# writer. At least 200 samples (the reader test reads a window of them). Usage: mcap_server_read_back.sh ARMOP_EXE SOURCE_DIR.
set -euo pipefail
exe=${1:?usage: mcap_server_read_back.sh ARMOP_EXE SOURCE_DIR}
src=${2:?usage: mcap_server_read_back.sh ARMOP_EXE SOURCE_DIR}
command -v node >/dev/null 2>&1 || { echo "node is not installed (bash install.sh)" >&2; exit 1; }
command -v curl >/dev/null 2>&1 || { echo "curl is not installed (bash install.sh)" >&2; exit 1; }

tmp=$(mktemp -d)
server=""
cleanup() {
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT
"$exe" serve --port 0 --data "$tmp/data" > "$tmp/serve.log" 2>&1 &
server=$!
url=""
for _ in $(seq 1 100); do
  url=$(grep -a -o 'operator URL http://[^ ]*' "$tmp/serve.log" | head -1 | cut -d' ' -f3 || true)
  [ -n "$url" ] && break
  sleep 0.1
done
[ -n "$url" ] || { echo "armop serve printed no URL:" >&2; cat "$tmp/serve.log" >&2; exit 1; }
base=${url%%/\?token=*}
token=${url##*token=}
api() { curl -sS --fail-with-body -H "Authorization: Bearer $token" "$@"; }
field() { node -e 'let s="";process.stdin.on("data",d=>s+=d).on("end",()=>console.log(JSON.parse(s)[process.argv[1]]))' "$1"; }

plan=$(api -H 'Content-Type: application/json' -d '{"from":[0.55,0.45],"to":[0.45,0.55],"duration":5}' "$base/api/plans" | field id)
for _ in $(seq 1 200); do
  status=$(api "$base/api/plans/$plan" | field status)
  [ "$status" = done ] && break
  [ "$status" = failed ] && { echo "plan failed" >&2; exit 1; }
  sleep 0.1
done
run=$(api -H 'Content-Type: application/json' -d "{\"plan_id\":\"$plan\"}" "$base/api/runs" | field id)
for _ in $(seq 1 300); do
  outcome=$(api "$base/api/runs/$run" | field outcome)
  [ "$outcome" != running ] && break
  sleep 0.1
done
[ "$outcome" = completed ] || { echo "run $run ended $outcome" >&2; exit 1; }
api "$base/api/runs/$run/log.csv" -o "$tmp/log.csv"
api "$base/api/runs/$run/log.mcap" -o "$tmp/log.mcap"
# The run began with an approach from the rest pose: both phases are in the files.
grep -q ',approach,' "$tmp/log.csv" && grep -q ',trajectory,' "$tmp/log.csv"

ARMOP_MCAP="$tmp/log.mcap" ARMOP_LOG_CSV="$tmp/log.csv" ARMOP_EXPECT_TRAJECTORY="plan $plan" \
  node --test "$src/tests/web/mcap_read_back.test.mjs"
