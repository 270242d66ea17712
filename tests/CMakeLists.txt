include(GoogleTest)

# Test tiers, as ctest labels (ctest -L unit|integration|browser; the test presets use them):
#  - unit: in-process tests that start neither the armop executable nor a server, so a change to
#    the model, planner, control, vision or hardware libraries can be checked in minutes;
#  - integration: the tests that run the real `armop` (ARMOP_EXE: the CLI tests, `armop serve`
#    behind the HTTP tests, the fault matrix) or run the operator core's live runs in process;
#  - browser: web_e2e, chromium through playwright.
# The label goes to a whole executable, so a file with one test that runs armop is integration.
# The server files that are, by name or by this list:
set(ARMOP_INTEGRATION_TESTS server_fault_matrix_test server_operator_test server_sweep_test)

# One executable per test file: tests/<module>/<name>_test.cpp -> <module>_<name>_test.
function(armop_add_tests module)
  file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*_test.cpp)
  foreach(src IN LISTS test_sources)
    get_filename_component(name ${src} NAME_WE)
    set(target ${module}_${name})
    add_executable(${target} ${src})
    target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main armop_warnings)
    target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
    target_compile_definitions(${target} PRIVATE
      ARMOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      ARMOP_BINARY_DIR="${PROJECT_BINARY_DIR}")
    set(label unit)
    if(target MATCHES "^server_(cli|http)_" OR target IN_LIST ARMOP_INTEGRATION_TESTS)
      set(label integration)
    else()
      # A unit label is a promise that the file starts no process: hold new tests to it rather
      # than let `ctest -L unit` grow slow and flaky unnoticed.
      file(READ ${src} text)
      if(text MATCHES "run_armop\\(|ServeProcess")
        message(FATAL_ERROR "${src} runs the armop executable: name it cli_*/http_*_test.cpp or "
                            "add ${target} to ARMOP_INTEGRATION_TESTS in ${CMAKE_CURRENT_LIST_FILE}")
      endif()
    endif()
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS ${label})
  endforeach()
endfunction()

armop_add_tests(model armop_model)
armop_add_tests(planner armop_planner)
armop_add_tests(control armop_control)
armop_add_tests(vision armop_vision)
armop_add_tests(hardware armop_hardware)
armop_add_tests(server armop_app)

# The CLI tests run the real executable.
file(GLOB server_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cpp)
foreach(src IN LISTS server_tests)
  get_filename_component(name ${src} NAME_WE)
  add_dependencies(server_${name} armop)
  target_compile_definitions(server_${name} PRIVATE ARMOP_EXE="$<TARGET_FILE:armop>")
endforeach()

# The HTTP edge's requests and documents (server/src/http/), tested without a server.
target_include_directories(server_api_documents_test PRIVATE ${PROJECT_SOURCE_DIR}/server/src/http)
target_link_libraries(server_api_documents_test PRIVATE nlohmann_json::nlohmann_json)

# --- server_http_api_test (owner: http) ---
# It talks to `armop serve` through httplib::Client: it needs httplib's compile definitions (they
# change the client's layout) and library.
target_link_libraries(server_http_api_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_http_api_test ---
# --- server_http_hardware_test (owner: hardware) ---
target_link_libraries(server_http_hardware_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_http_hardware_test ---
# --- server_http_obstacles_test (owner: obstacles) ---
target_link_libraries(server_http_obstacles_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_http_obstacles_test ---
# --- server_http_camera_test (owner: vserve) ---
target_link_libraries(server_http_camera_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_http_camera_test ---
# --- server_http_abuse_test (owner: load) ---
target_link_libraries(server_http_abuse_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
target_link_libraries(server_connection_gate_test PRIVATE PkgConfig::HTTPLIB)
# --- end server_http_abuse_test ---
# --- server_http_security_test (owner: sec) ---
target_link_libraries(server_http_security_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_http_security_test ---
# --- server_http_hardening_test (owner: serveh) ---
target_link_libraries(server_http_hardening_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_http_hardening_test ---

# --- fuzz targets and their corpus replays (owner: harden) ---
option(ARMOP_FUZZ_REPLAY "Build and register the fuzz corpora's replay tests (fuzz_replay_*)" ON)
if(ARMOP_FUZZ OR ARMOP_FUZZ_REPLAY)
  add_subdirectory(fuzz)
endif()
# --- end fuzz ---

add_test(NAME layering_check COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layering_check.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(layering_check PROPERTIES LABELS unit)

if(ARMOP_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# --- web_e2e (browser UI end to end; owner: web) ---
# The real `armop serve` in Debian's chromium through playwright-core (web/node_modules). Fails,
# never skips, when chromium or node_modules are missing: install.sh installs both.
find_program(ARMOP_NODE node)
if(NOT ARMOP_NODE)
  set(ARMOP_NODE node)  # not found: the test fails when run, it is not left out
endif()
add_test(NAME web_e2e
  COMMAND ${ARMOP_NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/web/e2e.test.mjs
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(web_e2e PROPERTIES
  ENVIRONMENT "ARMOP_EXE=$<TARGET_FILE:armop>"
  TIMEOUT 300
  RUN_SERIAL TRUE
  LABELS browser)
# --- end web_e2e ---

# --- mcap_read_back (run log MCAP read by @mcap/core against the CSV; owner: mcap) ---
# armop plan + armop simulate --mcap, then node --test with Foxglove's reader from web/node_modules.
# Fails, never skips, when node or web/node_modules are missing: install.sh installs both.
add_test(NAME mcap_read_back
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/mcap_read_back.sh $<TARGET_FILE:armop> ${PROJECT_SOURCE_DIR})
set_tests_properties(mcap_read_back PROPERTIES TIMEOUT 300 LABELS integration)
# The same check on what armop serve serves: a run's log.mcap and log.csv downloads.
add_test(NAME mcap_server_read_back
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/mcap_server_read_back.sh $<TARGET_FILE:armop> ${PROJECT_SOURCE_DIR})
set_tests_properties(mcap_server_read_back PROPERTIES TIMEOUT 300 LABELS integration)
# --- end mcap_read_back ---
# --- server_fault_matrix_test (owner: faults) ---
# The fault matrix's server rows (kill -9, disk full) talk to `armop serve` through httplib.
target_link_libraries(server_fault_matrix_test PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# --- end server_fault_matrix_test ---
