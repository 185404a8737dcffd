# hopperflow::sim — the 2D DEM solver for the quasi-2D hopper.
# The engine (particles, contact law, walls, neighbour search, integrator) is listed here;
# the hopper scene layer (scene files, filling, re-injection, observers, outputs) in scene.cmake.
add_library(hopperflow_sim INTERFACE)
add_library(hopperflow::sim ALIAS hopperflow_sim)
target_include_directories(hopperflow_sim INTERFACE include)
target_link_libraries(hopperflow_sim INTERFACE hopperflow::core hopperflow::cg)
include(${CMAKE_CURRENT_SOURCE_DIR}/scene.cmake OPTIONAL)
