# armop_planner: drawn paths (SVG), inverse kinematics along a path, timing-optimal joint splines,
# feed-forward; obstacles (assimp meshes, FCL collision and clearance) and OMPL planning around
# them. Uses the robot model only.
file(GLOB ARMOP_PLANNER_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(armop_planner ${ARMOP_PLANNER_SOURCES})
target_include_directories(armop_planner PUBLIC include)
target_link_libraries(armop_planner PUBLIC armop_model
  PRIVATE tinyxml2::tinyxml2 fcl assimp::assimp ${OMPL_LIBRARIES} armop_warnings)
target_include_directories(armop_planner SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})
