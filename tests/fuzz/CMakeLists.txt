# Fuzz targets (owner: harden). Each <name>_fuzz.cpp defines LLVMFuzzerTestOneInput for one input
# path; corpus/<name>/ holds its seeds, regressions/<name>/ every input that once failed it.
#  - ARMOP_FUZZ=ON (clang): <name>_fuzz, a libFuzzer executable (tests/fuzz/run.sh runs them).
#  - ARMOP_FUZZ_REPLAY=ON (default, gcc): fuzz_replay_<name>, the same source under
#    replay_main.cpp, registered with ctest, feeding it the corpus and the regressions.
set(ARMOP_FUZZ_TARGETS
  svg:armop_planner
  scene:armop_app
  mesh:armop_planner
  socketcand:armop_hardware
  powercube:armop_hardware
  trajectory_csv:armop_model
  http:armop_app
  calibration:armop_vision)

foreach(entry IN LISTS ARMOP_FUZZ_TARGETS)
  string(REPLACE ":" ";" parts ${entry})
  list(GET parts 0 name)
  list(GET parts 1 lib)
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/${name}_fuzz.cpp)
  if(ARMOP_FUZZ)
    set(target ${name}_fuzz)
    add_executable(${target} ${src})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    set(target fuzz_replay_${name})
    add_executable(${target} ${src} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
    add_test(NAME ${target}
      COMMAND ${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
                        ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    # In-process and quick: part of the unit tier; `fuzz` selects the replays alone.
    set_tests_properties(${target} PROPERTIES TIMEOUT 300 LABELS "unit;fuzz")
  endif()
  target_link_libraries(${target} PRIVATE ${lib} armop_warnings)
  target_compile_definitions(${target} PRIVATE ARMOP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
