# armop_hardware: the hardware path. CAN transports (SocketCAN, a socketcand client, an in-process
# virtual bus with wire time), the PowerCube protocol and driver (a RobotBackend), the module
# emulator with fault injection and its socketcand server. Sits on
# armop_control (RobotBackend, the loop) and armop_model; never includes planner, vision or server.
file(GLOB ARMOP_HARDWARE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(armop_hardware ${ARMOP_HARDWARE_SOURCES})
target_include_directories(armop_hardware PUBLIC include)
target_link_libraries(armop_hardware PUBLIC armop_control armop_model
                      PRIVATE PkgConfig::SOCKETCAN armop_warnings)
