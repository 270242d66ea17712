# armop_vision: marker geometry to joint angles (eq. 32); cameras and detection come with the vision
# issue. Uses the robot model only.
file(GLOB ARMOP_VISION_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(armop_vision ${ARMOP_VISION_SOURCES})
target_include_directories(armop_vision PUBLIC include)
# OpenCV is public: frames cross vision's headers as cv::Mat.
target_link_libraries(armop_vision PUBLIC armop_model ${OpenCV_LIBS} PRIVATE armop_warnings)
target_include_directories(armop_vision SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
