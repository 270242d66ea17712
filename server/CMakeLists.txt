# armop_app, in rooms with one-way arrows (tests/layering_check.sh; headers in include/armop/server):
#   src/scene/     the scene and what is composed from it (obstacles, the camera feedback's parts)
#   src/commands/  the commands as library calls (plan, simulate, run, sweep, template) and the
#                  one RunSession they and the server run a trajectory with
#   src/services/  the operator server's services (robot loop, plans, camera, store, live events,
#                  MCAP, tokens) behind the Operator facade
#   src/http/      the HTTP edge: routes, the connection gate, requests and documents (its JSON)
# armop: the thin CLI front end over armop_app (src/cli/: flags and printing).
file(GLOB ARMOP_APP_SOURCES CONFIGURE_DEPENDS src/scene/*.cpp src/commands/*.cpp
     src/services/*.cpp src/http/*.cpp)
add_library(armop_app ${ARMOP_APP_SOURCES})
target_include_directories(armop_app PUBLIC include)
target_link_libraries(armop_app
  PUBLIC armop_planner armop_control armop_hardware armop_vision armop_model
  PRIVATE yaml-cpp nlohmann_json::nlohmann_json spdlog::spdlog PkgConfig::HTTPLIB SQLite::SQLite3
          armop_warnings)
target_include_directories(armop_app SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})

file(GLOB ARMOP_CLI_SOURCES CONFIGURE_DEPENDS src/cli/*.cpp)
add_executable(armop ${ARMOP_CLI_SOURCES})
target_link_libraries(armop PRIVATE armop_app CLI11::CLI11 spdlog::spdlog armop_warnings)
target_compile_definitions(armop_app PRIVATE ARMOP_DEFAULT_SCENE="${PROJECT_SOURCE_DIR}/scenes/powercube-2dof/scene.yaml")
target_link_libraries(armop_app PRIVATE armop_web_assets)
