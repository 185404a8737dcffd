# Tests of sim/: the engine's tests here, the hopper scene layer's in scene_tests.cmake.
hopper_add_test(sim_contact_kernel_test SOURCES contact_kernel_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_collision_test SOURCES collision_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_friction_test SOURCES friction_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_safety_test SOURCES safety_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_neighbour_test SOURCES neighbour_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_rest_test SOURCES rest_test.cpp LIBS hopperflow::sim LABELS slow)
include(${CMAKE_CURRENT_SOURCE_DIR}/scene_tests.cmake)  # the scene layer's tests: required
hopper_add_test(sim_pair_kernel_test SOURCES pair_kernel_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_time_step_test SOURCES time_step_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_test_needs_hopper(sim_time_step_test)
hopper_add_test(sim_thread_count_test SOURCES thread_count_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(sim_thread_count_hopper_test SOURCES thread_count_hopper_test.cpp LIBS hopperflow::sim LABELS slow)
