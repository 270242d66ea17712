# armop_control: robot backends (simulated plant), linearization, the QP solver, MPC and baseline
# controllers, the closed loop. Uses the robot model only (never planner or vision).
file(GLOB ARMOP_CONTROL_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(armop_control ${ARMOP_CONTROL_SOURCES})
target_include_directories(armop_control PUBLIC include)
target_link_libraries(armop_control PUBLIC armop_model PRIVATE yaml-cpp armop_warnings)
