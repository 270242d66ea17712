#!/usr/bin/env bash
# The bounded load test of issue 13 ("Load"): on loopback, `armop serve --camera synthetic` runs a
# plan at 500 Hz (a scene extending the default one with control.dt = 0.002) on the simulated
# robot while 50 live-stream clients read /api/events and two `wrk` runs load GET /api/status and
# GET /api/camera/snapshot.jpg for the duration. It prints wrk's requests/s and latency
# percentiles, what the stream clients received, the loop's missed deadlines and wake-up jitter
# (from /api/status and the run's own log) and the Stop latency after the load. Target: zero
# missed deadlines. It measures; it asserts nothing but that every request it makes is answered
# as the API documents (exit 1 otherwise).
#
#   tests/load/run.sh [--armop build/server/armop] [--seconds 60] [--streams 50]
#                     [--connections 32] [--threads 2] [--keep DIR]
#   tests/load/run.sh --smoke     # 3 s, 5 streams, 4 connections: that it all works
#   tests/load/run.sh --no-load   # the same run without streams and wrk: the machine's baseline
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
armop="$root/build/server/armop"
seconds=60
streams=50
connections=32
threads=2
keep=""
while [ $# -gt 0 ]; do
  case "$1" in
    --armop) armop="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    --streams) streams="$2"; shift 2 ;;
    --connections) connections="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --keep) keep="$2"; shift 2 ;;
    --smoke) seconds=3; streams=5; connections=4; threads=1; shift ;;
    --no-load) streams=0; connections=0; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "load: unknown argument $1" >&2; exit 2 ;;
  esac
done
for tool in wrk curl jq awk; do
  command -v "$tool" >/dev/null || { echo "load: $tool is missing (bash install.sh installs it)" >&2; exit 1; }
done
[ -x "$armop" ] || { echo "load: no armop at $armop (build first)" >&2; exit 1; }

work="${keep:-$(mktemp -d /tmp/armop-load-XXXXXX)}"
mkdir -p "$work"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  [ -n "$keep" ] || rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "load: $*" >&2; [ -f "$work/serve.err" ] && tail -5 "$work/serve.err" >&2; exit 1; }

cat > "$work/scene-500hz.yaml" <<EOF
# tests/load/run.sh: the default scene at 500 Hz. The run must outlast the load to be measured:
# armop serve stops a run after 5 missed deadlines in a row (safe_stop.max_missed_deadlines, on
# the simulated backend too), which at 2 ms is any 10 ms stall; here misses are counted instead.
extends: $root/scenes/powercube-2dof/scene.yaml
control: {dt: 0.002}
safe_stop: {max_missed_deadlines: 0}
EOF

# The default of 32 live streams would refuse 18 of the 50 clients.
"$armop" serve --port 0 --data "$work/data" --scene "$work/scene-500hz.yaml" --camera synthetic \
  --max-streams $((streams > 32 ? streams : 32)) > "$work/serve.out" 2> "$work/serve.err" &
pids+=($!)
for _ in $(seq 600); do
  grep -q "viewer URL" "$work/serve.out" 2>/dev/null && break
  kill -0 "${pids[0]}" 2>/dev/null || fail "armop serve exited"
  sleep 0.1
done
url_line="$(grep -m1 'operator URL' "$work/serve.out")" || fail "armop serve printed no URL"
port="$(sed -E 's#.*127\.0\.0\.1:([0-9]+)/.*#\1#' <<<"$url_line")"
token="$(sed -E 's#.*token=([0-9a-f]+).*#\1#' <<<"$url_line")"
base="http://127.0.0.1:$port"
auth="Authorization: Bearer $token"

# api METHOD PATH EXPECTED_STATUS [BODY]: the answer's body; exit 1 on any other status.
api() {
  local out status
  out="$(curl -s -m 60 -X "$1" -H "$auth" -H 'Content-Type: application/json' \
    ${4:+--data "$4"} -w '\n%{http_code}' "$base$2")" || fail "$1 $2: no answer"
  status="${out##*$'\n'}"
  [ "$status" = "$3" ] || fail "$1 $2: status $status (expected $3): ${out%$'\n'*}"
  printf '%s' "${out%$'\n'*}"
}

echo "load: armop serve on port $port, scene at 500 Hz, camera synthetic, work dir $work" >&2
period="$(api GET /api/scene 200 | jq -r '.control.dt')"
[ "$period" = "0.002" ] || fail "the scene's period is $period, not 0.002"
# A move long enough to outlast the load (approach + trajectory), planned at 500 Hz.
duration=$((seconds + 15))
plan="$(api POST /api/plans 202 "{\"from\":[0.6,0.2],\"to\":[0.0,1.0636],\"duration\":$duration}" | jq -r .id)"
for _ in $(seq 1200); do
  st="$(api GET "/api/plans/$plan" 200 | jq -r .status)"
  [ "$st" = done ] && break
  [ "$st" = queued ] || [ "$st" = running ] || fail "plan $plan ended $st"
  sleep 0.1
done
for _ in $(seq 600); do
  curl -s -o /dev/null -w '%{http_code}' -H "$auth" "$base/api/camera/snapshot.jpg" | grep -q 200 && break
  sleep 0.1
done

# The live-stream clients: each reads until a few seconds after the load and says how many bytes
# it received (curl prints that when --max-time ends it).
stream_pids=()
for i in $(seq "$streams"); do
  curl -s -N -m $((seconds + 12)) -H "$auth" -o /dev/null -w '%{size_download}' \
    "$base/api/events" > "$work/stream-$i.bytes" 2>/dev/null &
  stream_pids+=($!)
  pids+=($!)
done
sleep 1

loop0="$(api GET /api/status 200 | jq -c .loop)"
run="$(api POST /api/runs 201 "{\"plan_id\":\"$plan\"}" | jq -r .id)"
for _ in $(seq 600); do
  [ "$(api GET /api/status 200 | jq -r '.run.phase // empty')" = trajectory ] && break
  sleep 0.1
done

if [ "$connections" -gt 0 ]; then
  wrk -t"$threads" -c"$connections" -d"${seconds}s" --latency -H "$auth" "$base/api/status" \
    > "$work/wrk-status.txt" &
  wrk_status=$!
  wrk -t"$threads" -c"$connections" -d"${seconds}s" --latency -H "$auth" \
    "$base/api/camera/snapshot.jpg" > "$work/wrk-snapshot.txt" &
  wrk_snapshot=$!
  wait "$wrk_status" || fail "wrk on /api/status failed"
  wait "$wrk_snapshot" || fail "wrk on /api/camera/snapshot.jpg failed"
else
  sleep "$seconds"
  echo "(no wrk: --no-load)" | tee "$work/wrk-status.txt" > "$work/wrk-snapshot.txt"
fi

status1="$(api GET /api/status 200)"
loop1="$(jq -c .loop <<<"$status1")"
[ "$(jq -r '.run.id // empty' <<<"$status1")" = "$run" ] || fail "the run ended during the load: $(api GET "/api/runs/$run" 200)"
stop_s="$(curl -s -o /dev/null -m 10 -X POST -H "$auth" -w '%{time_total}' "$base/api/stop")" || fail "Stop not answered"
for _ in $(seq 600); do
  [ "$(api GET "/api/runs/$run" 200 | jq -r .outcome)" != running ] && break
  sleep 0.1
done
outcome="$(api GET "/api/runs/$run" 200 | jq -r .outcome)"
for p in "${stream_pids[@]}"; do wait "$p" || true; done
api GET "/api/runs/$run/log.csv" 200 > "$work/run.csv"

echo
echo "## armop load test: ${seconds} s, ${streams} stream clients, wrk -t${threads} -c${connections} per endpoint, run at 500 Hz"
for f in status snapshot; do
  echo
  echo "### wrk GET /api/$([ $f = status ] && echo status || echo camera/snapshot.jpg)"
  grep -E "no wrk|Requests/sec|Transfer/sec|requests in|Non-2xx|Socket errors|^ +(50|75|90|99)%" "$work/wrk-$f.txt" | sed 's/^ *//'
done
echo
echo "### live streams"
total=0; least=""
for i in $(seq "$streams"); do
  b="$(cat "$work/stream-$i.bytes" 2>/dev/null || echo 0)"
  total=$((total + b)); if [ -z "$least" ] || [ "$b" -lt "$least" ]; then least="$b"; fi
done
echo "received (GET /api/events, ${streams} clients): $((total / 1024)) KiB in all, the least by one client $((${least:-0} / 1024)) KiB"
echo
echo "### control loop (500 Hz)"
jq -rn --argjson a "$loop0" --argjson b "$loop1" \
  '"ticks from the start of the run to the end of the load: \($b.ticks - $a.ticks), missed deadlines: \($b.missed_deadlines - $a.missed_deadlines), scheduling: \($b.scheduling)"'
# Wake-up lateness and step time over the run's samples, from its log.
awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) { if ($i == "lateness_us") l = i; if ($i == "solve_time_us") s = i; if ($i == "step_time_us") s = i } next }
  { print $l > "/dev/stderr"; if (s) print $s }' "$work/run.csv" 2> "$work/lateness.txt" > "$work/step.txt" || true
pct() { sort -g "$1" | awk -v p="$2" '{ v[NR] = $1 } END { if (NR == 0) { print "n/a"; exit } r = int(p * NR + 0.999999); if (r < 1) r = 1; printf "%.0f", v[r] }'; }
echo "wake-up lateness over the run's $(wc -l < "$work/lateness.txt") samples [us]: p50 $(pct "$work/lateness.txt" 0.5), p99 $(pct "$work/lateness.txt" 0.99), p99.9 $(pct "$work/lateness.txt" 0.999), max $(pct "$work/lateness.txt" 1)"
echo "the loop's worst lateness since start: $(jq -rn --argjson b "$loop1" '$b.lateness_max * 1e6 | floor') us"
echo
echo "### Stop after the load"
echo "POST /api/stop answered in $(awk -v s="$stop_s" 'BEGIN { printf "%.1f", s * 1000 }') ms; the run ended $outcome"
