# hopperflow::sim — the 2D DEM solver for the quasi-2D hopper.
add_library(hopperflow_sim INTERFACE)
add_library(hopperflow::sim ALIAS hopperflow_sim)
target_include_directories(hopperflow_sim INTERFACE include)
target_link_libraries(hopperflow_sim INTERFACE hopperflow::core hopperflow::cg)
