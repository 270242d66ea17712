#!/usr/bin/env bash
# Builds the suite under sanitizers, each in its own build directory, and runs it with ctest:
#
#   tests/sanitize.sh [asan|tsan|all (default)]
#
#   asan  gcc -fsanitize=address,undefined (halting on the first report) in ${ARMOP_SANITIZE_BUILD:-build}-asan:
#         every test.
#   tsan  gcc -fsanitize=thread in ${ARMOP_SANITIZE_BUILD:-build}-tsan: the tests of the loop, the
#         server and everything else with threads (TSAN_TESTS below).
#
# ARMOP_SANITIZE_JOBS (default 2) bounds the build's parallelism; extra ctest arguments go in
# ARMOP_SANITIZE_CTEST (e.g. "-E web_e2e"). Prints each part's result and wall time; exits
# non-zero when a build fails or a test fails (a sanitizer report fails its test). Not part of
# .ci/run: a sanitized build and run costs far more than the ordinary one.
set -uo pipefail

which=${1:-all}
root=$(cd "$(dirname "$0")/.." && pwd)
prefix=${ARMOP_SANITIZE_BUILD:-build}
case $prefix in /*) ;; *) prefix=$root/$prefix ;; esac
jobs=${ARMOP_SANITIZE_JOBS:-2}
read -r -a ctest_extra <<<"${ARMOP_SANITIZE_CTEST:-}"
# Threads: the control loop and its watchdog, the CAN transports and emulator, the event hub,
# the run store's writer, Operator, the HTTP server (its gate and workers) and the clients of
# armop serve.
TSAN_TESTS='^(LoopRunner|WallClock|ClosedLoop|EventHub|RunStoreTest|OperatorFixture|VirtualBus|SocketcandClient|SocketcandTwoProcesses|PowerCubeDriver|LoopWatchdog|HttpApi|HttpHardware)\.'

launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
status=0

part() {  # name, flags, sanitizer runtime options variable, ctest filter
  local name=$1 flags=$2 filter=$3 dir=$prefix-$1 start=$SECONDS
  local log=$dir/sanitize.log  # inside the build directory (ignored by git)
  mkdir -p "$dir"
  echo "== $name: building in $dir"
  if ! cmake -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DARMOP_BUILD_BENCH=OFF \
      "${launcher[@]}" -DCMAKE_CXX_FLAGS="$flags -fno-omit-frame-pointer" \
      -DCMAKE_EXE_LINKER_FLAGS="$flags" >"$log" 2>&1 ||
     ! cmake --build "$dir" -j"$jobs" >>"$log" 2>&1; then
    echo "== $name: BUILD FAILED after $((SECONDS - start)) s (see $log)"
    tail -20 "$log"
    status=1
    return
  fi
  echo "== $name: built in $((SECONDS - start)) s; running ctest ${filter:+-R '$filter'}"
  local args=(--test-dir "$dir" --output-on-failure "${ctest_extra[@]}")
  [ -n "$filter" ] && args+=(-R "$filter")
  if ctest "${args[@]}" >>"$log" 2>&1; then
    echo "== $name: PASSED, $((SECONDS - start)) s in all"
  else
    echo "== $name: FAILED, $((SECONDS - start)) s in all; failures:"
    grep -E "^\s*[0-9]+ - |(Failed|\*\*\*Exception|Timeout)" "$log" | tail -30
    status=1
  fi
  grep -E "tests passed|tests failed" "$log" | tail -1
}

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1}
case $which in
  asan) part asan "-fsanitize=address,undefined -fno-sanitize-recover=undefined" "" ;;
  tsan) part tsan "-fsanitize=thread" "$TSAN_TESTS" ;;
  all)
    part asan "-fsanitize=address,undefined -fno-sanitize-recover=undefined" ""
    part tsan "-fsanitize=thread" "$TSAN_TESTS"
    ;;
  *) echo "usage: tests/sanitize.sh [asan|tsan|all]" >&2; exit 2 ;;
esac
exit $status
