#!/usr/bin/env bash
# Runs every libFuzzer target of tests/fuzz for a bounded time:
#
#   tests/fuzz/run.sh [seconds-per-target (default 60)] [target ...]
#
# Configures a clang build (ARMOP_FUZZ=ON: coverage + ASan + UBSan; directory $ARMOP_FUZZ_BUILD,
# default build-fuzz), builds the targets and runs each for the given time on its seed corpus
# (tests/fuzz/corpus/<target>, read only; what the fuzzer adds goes to <build>/fuzz-corpus). Prints
# executions and findings per target. A finding (crash, timeout, leak, out of memory) is left in
# <build>/fuzz-findings/<target>/; fix it, then copy the input to tests/fuzz/regressions/<target>/
# so that ctest's fuzz_replay_<target> keeps it fixed. Exit status 1 when anything was found.
set -euo pipefail

seconds=${1:-60}
shift || true
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
build=${ARMOP_FUZZ_BUILD:-build-fuzz}
case $build in /*) ;; *) build=$root/$build ;; esac
jobs=${ARMOP_FUZZ_JOBS:-2}
all=(svg scene mesh socketcand powercube trajectory_csv http calibration)
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")

mkdir -p "$build"
launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S "$root" -B "$build" -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DARMOP_FUZZ=ON -DARMOP_BUILD_BENCH=OFF "${launcher[@]}" >"$build/fuzz-configure.log" 2>&1 ||
  { cat "$build/fuzz-configure.log"; exit 2; }
cmake --build "$build" -j"$jobs" --target "${targets[@]/%/_fuzz}" >"$build/fuzz-build.log" 2>&1 ||
  { tail -50 "$build/fuzz-build.log"; exit 2; }

# Per-target libFuzzer options. mesh: assimp 5.2's STL importer itself loses its half-built
# aiNode and aiMesh (1 144 + 1 320 bytes) on some malformed ASCII files (tests/fuzz/regressions/mesh/
# has one); that is inside the library, so leak detection (per input and at exit) is off for that
# target only.
declare -A extra=([http]="-dict=$here/http.dict" [mesh]="-detect_leaks=0")
declare -A environment=([mesh]="ASAN_OPTIONS=detect_leaks=0")
status=0
printf '%-16s %8s %12s %10s %8s  %s\n' target seconds executions exec/s corpus findings
for t in "${targets[@]}"; do
  work=$build/fuzz-corpus/$t
  findings=$build/fuzz-findings/$t
  rm -rf "$findings"  # this run's findings only (copy a finding before running again)
  mkdir -p "$work" "$findings"
  log=$build/fuzz-$t.log
  set +e
  (cd "$build" && env ${environment[$t]:-} "$build/tests/fuzz/${t}_fuzz" -max_total_time="$seconds" -timeout=10 \
      -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$findings/" ${extra[$t]:-} \
      "$work" "$here/corpus/$t") >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  rate=$(grep -oE 'stat::average_exec_per_sec: +[0-9]+' "$log" | grep -o '[0-9]*$' || echo 0)
  corpus=$(find "$work" -type f | wc -l)
  found=$(ls "$findings" | wc -l)
  names=$(ls "$findings" | tr '\n' ' ')
  if [ "$rc" -ne 0 ] || [ "$found" -gt 0 ]; then status=1; fi
  printf '%-16s %8s %12s %10s %8s  %s\n' "$t" "$seconds" "${execs:-0}" "${rate:-0}" "$corpus" \
    "${found}${names:+ ($names)}$([ "$rc" -ne 0 ] && echo " exit $rc, see $log")"
done
exit $status
