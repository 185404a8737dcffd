# GoogleTest suites, one folder per library. Register a test with hopper_add_test (cmake/HopperAddTest.cmake).
add_library(hopper_test_main STATIC test_main.cpp)
target_include_directories(hopper_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hopper_test_main PUBLIC hopperflow::core GTest::gtest GTest::gmock)

add_subdirectory(core)
add_subdirectory(cg)
add_subdirectory(sim)
add_subdirectory(exp/loadcell)
add_subdirectory(exp/video)
add_subdirectory(fit)
if(HOPPER_BUILD_APPS)
  add_subdirectory(apps)
endif()
