# armop_control, in three rooms with one-way arrows (tests/layering_check.sh):
#  - control/ (src, include): the controllers. The RobotBackend interface, linearization, the QP
#    solver, MPC, the estimator, PID, feed-forward, the hold controller.
#  - control/loop/: the loop that drives a controller on a backend. LoopRunner, its clocks and
#    safe stop, the run log, the SPSC ring, the loop watchdog. It uses the controllers.
#  - control/backends/: what the loop drives in simulation and in front of real hardware. The
#    simulated plant, the camera feedback decorator and its faults, the feedback switch, and
#    ClosedLoop (a simulated run). It uses the loop and the controllers.
# It uses the robot model only (never planner, vision or server). control/hardware/ (its own
# library) sits on top of all three.
file(GLOB ARMOP_CONTROL_SOURCES CONFIGURE_DEPENDS src/*.cpp loop/src/*.cpp backends/src/*.cpp)
add_library(armop_control ${ARMOP_CONTROL_SOURCES})
target_include_directories(armop_control PUBLIC include loop/include backends/include)
target_link_libraries(armop_control PUBLIC armop_model PRIVATE yaml-cpp armop_warnings)
