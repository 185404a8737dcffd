# Tests of sim/: the engine's tests here, the hopper scene layer's in scene_tests.cmake.
include(${CMAKE_CURRENT_SOURCE_DIR}/scene_tests.cmake OPTIONAL)
