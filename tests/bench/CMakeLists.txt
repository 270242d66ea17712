# armop-bench: Google Benchmark figures (medians), never asserted in tests.
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# serve_bench.cpp is its own program (it has a main and talks to armop serve), not a Google
# Benchmark source.
list(FILTER bench_sources EXCLUDE REGEX "/serve_bench\\.cpp$")
list(FILTER bench_sources EXCLUDE REGEX "/abuse_bench\\.cpp$")  # armop-abuse-bench, below
add_executable(armop-bench ${bench_sources})
target_link_libraries(armop-bench PRIVATE armop_app armop_control armop_planner armop_model
                      benchmark::benchmark nlohmann_json::nlohmann_json armop_warnings)

# --- armop-serve-bench (owner: bench) ---
# The operator server's figures (loop jitter under stream load, stream latency, run start, page
# load) against the real `armop serve`. Built by the default build so it cannot rot; deliberately
# not in ctest: it measures, it does not assert. It talks HTTP through httplib::Client, which
# needs httplib's compile definitions (they change the client's layout).
add_executable(armop-serve-bench serve_bench.cpp)
target_link_libraries(armop-serve-bench PRIVATE armop_app PkgConfig::HTTPLIB
                      nlohmann_json::nlohmann_json armop_warnings)
target_include_directories(armop-serve-bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(armop-serve-bench PRIVATE
  ARMOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}" ARMOP_EXE="$<TARGET_FILE:armop>")
add_dependencies(armop-serve-bench armop)
# --- end armop-serve-bench ---

# --- armop-abuse-bench (owner: load) ---
# Stop's latency under slowloris, never-reading streams and idle connections against the real
# `armop serve` (issue 13); measures, never asserts, so not in ctest.
add_executable(armop-abuse-bench abuse_bench.cpp)
target_link_libraries(armop-abuse-bench PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
                      armop_warnings)
target_include_directories(armop-abuse-bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(armop-abuse-bench PRIVATE
  ARMOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}" ARMOP_EXE="$<TARGET_FILE:armop>")
add_dependencies(armop-abuse-bench armop)
# --- end armop-abuse-bench ---
