# armop_vision: marker geometry to joint angles (eq. 32); cameras and detection come with the vision
# issue. Uses the robot model only.
file(GLOB ARMOP_VISION_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(armop_vision ${ARMOP_VISION_SOURCES})
target_include_directories(armop_vision PUBLIC include)
# OpenCV is public: frames cross vision's headers as cv::Mat.
target_link_libraries(armop_vision PUBLIC armop_model ${OpenCV_LIBS} PRIVATE armop_warnings)
target_include_directories(armop_vision SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
# GenICam cameras through Aravis (Debian libaravis-dev, install.sh); without it aravis: sources
# report that the build has no Aravis support.
pkg_check_modules(ARAVIS QUIET IMPORTED_TARGET aravis-0.8)
if(ARAVIS_FOUND)
  target_link_libraries(armop_vision PRIVATE PkgConfig::ARAVIS)
  target_compile_definitions(armop_vision PRIVATE ARMOP_HAVE_ARAVIS)
else()
  message(STATUS "aravis-0.8 not found: armop_vision builds without GenICam cameras")
endif()
