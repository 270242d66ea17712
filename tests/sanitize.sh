#!/usr/bin/env bash
# Builds the suite under sanitizers, each in its own build directory, and runs it with ctest.
# .ci/run runs `tests/sanitize.sh all` after README command 2 (the ordinary suite); the README
# documents it as the stage CI adds. CMakePresets.json's asan and tsan presets repeat the flags
# and TSAN_TARGETS below, for IDEs: change both together.
#
#   tests/sanitize.sh [asan|tsan|all (default)]
#
#   asan  gcc AddressSanitizer + UndefinedBehaviorSanitizer (every report fatal) in
#         ${ARMOP_SANITIZE_BUILD:-build}-asan: the whole suite, the browser test and the fuzz
#         corpora's replays included.
#   tsan  gcc ThreadSanitizer in ${ARMOP_SANITIZE_BUILD:-build}-tsan: only the executables of the
#         tests with threads (TSAN_TARGETS) are built, and those tests run (TSAN_TESTS).
#
# Both builds are -O1 -g1: sanitizers want some optimisation to run at a tolerable speed, and line
# tables are enough for the reports' stacks. UBSan's `null` and `alignment` checks are left out:
# they instrument every member access and more than double the compile time (the whole CI run has
# to stay under 45 minutes on 2 cores), ASan itself reports every null dereference, and on x86-64
# a misaligned access is only UB on paper (Eigen asserts its own alignment; those asserts are on
# here because NDEBUG is not defined).
#
# ARMOP_SANITIZE_JOBS (default 2) bounds the build's and ctest's parallelism; extra ctest arguments
# go in ARMOP_SANITIZE_CTEST (e.g. "-E web_e2e"). Third-party leaks and races that are not ours
# are suppressed, each with its reason, in tests/sanitizers/. Prints each part's result and wall
# time; exits non-zero when a build fails or a test fails (a sanitizer report fails its test).
set -uo pipefail

which=${1:-all}
root=$(cd "$(dirname "$0")/.." && pwd)
prefix=${ARMOP_SANITIZE_BUILD:-build}
case $prefix in /*) ;; *) prefix=$root/$prefix ;; esac
jobs=${ARMOP_SANITIZE_JOBS:-2}
read -r -a ctest_extra <<<"${ARMOP_SANITIZE_CTEST:-}"

# Threads: the control loop and its watchdog, the CAN transports and emulator, the event hub, the
# run store's writer, Operator, the HTTP server (its connection gate and pools), the camera
# service, the fault matrix's live runs and the clients of armop serve (armop itself is built
# with the same sanitizer for them).
TSAN_TARGETS=(armop control_loop_test control_closed_loop_test hardware_can_bus_test
  hardware_socketcand_test hardware_powercube_driver_test server_event_hub_test
  server_run_store_test server_operator_test server_http_api_test server_http_hardware_test
  server_connection_gate_test server_http_abuse_test server_http_camera_test
  server_fault_matrix_test server_http_hardening_test)
TSAN_TESTS='^(LoopRunner|WallClock|ClosedLoop|EventHub|RunStoreTest|OperatorFixture|VirtualBus|CanErrorFrames|CanWireTime|SocketcandClient|SocketcandTwoProcesses|PowerCubeDriver|PowerCubeEmulator|LoopWatchdog|EveryFaultKind|HttpApi|HttpHardware|ServeBackendFlags|ConnectionGate|HttpAbuse|HttpCamera|EveryFault|FaultMatrixServer|ModuleWatchdogRefresh|HttpHardening)[./]'

launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
status=0

part() {  # name, sanitizer flags, ctest filter, build targets...
  local name=$1 flags=$2 filter=$3 dir=$prefix-$1 start=$SECONDS
  shift 3
  local targets=("$@")
  local log=$dir/sanitize.log  # inside the build directory (ignored by git)
  mkdir -p "$dir"
  echo "== $name: building in $dir${targets[*]:+ (${#targets[@]} targets)}"
  local build=(cmake --build "$dir" -j"$jobs")
  [ ${#targets[@]} -gt 0 ] && build+=(--target "${targets[@]}")
  if ! cmake -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=None -DARMOP_BUILD_BENCH=OFF \
      "${launcher[@]}" -DCMAKE_CXX_FLAGS="-O1 -g1 $flags -fno-omit-frame-pointer" \
      -DCMAKE_EXE_LINKER_FLAGS="$flags" >"$log" 2>&1 ||
     ! "${build[@]}" >>"$log" 2>&1; then
    echo "== $name: BUILD FAILED after $((SECONDS - start)) s (see $log)"
    grep -E "error|Error" "$log" | head -20
    status=1
    return
  fi
  local built=$((SECONDS - start))
  echo "== $name: built in $built s; running ctest ${filter:+-R '$filter'}"
  local args=(--test-dir "$dir" --output-on-failure -j"$jobs" "${ctest_extra[@]}")
  [ -n "$filter" ] && args+=(-R "$filter")
  if ctest "${args[@]}" >>"$log" 2>&1; then
    echo "== $name: PASSED: built in $built s, tests $((SECONDS - start - built)) s"
  else
    echo "== $name: FAILED: built in $built s, tests $((SECONDS - start - built)) s; the failures:"
    grep -E "^\s*[0-9]+ - |(\*\*\*Failed|\*\*\*Exception|\*\*\*Timeout)" "$log" | tail -30
    echo "   (the sanitizer reports: grep -n -A30 'ERROR: \\|runtime error\\|WARNING: ThreadSanitizer' $log)"
    status=1
  fi
  grep -E "tests passed|tests failed" "$log" | tail -1
}

supp=$root/tests/sanitizers
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$supp/lsan.supp:print_suppressions=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp}
asan_flags="-fsanitize=address,undefined -fno-sanitize=null,alignment -fno-sanitize-recover=undefined"
run_asan() { part asan "$asan_flags" ""; }
run_tsan() { part tsan "-fsanitize=thread" "$TSAN_TESTS" "${TSAN_TARGETS[@]}"; }
case $which in
  asan) run_asan ;;
  tsan) run_tsan ;;
  all) run_asan; run_tsan ;;
  *) echo "usage: tests/sanitize.sh [asan|tsan|all]" >&2; exit 2 ;;
esac
exit $status
