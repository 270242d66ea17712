# armop_app: scene loading, the commands as library calls (plan, simulate, ...), the operator
# server's services (src/app/) and its HTTP front end (src/http/), results as data.
# armop: the thin CLI front end over armop_app (src/cli/).
file(GLOB ARMOP_APP_SOURCES CONFIGURE_DEPENDS src/*.cpp src/app/*.cpp src/http/*.cpp)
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
