# hopperflow::cg — coarse-graining (kernel, grid, time averaging) shared by sim/ and exp/.
add_library(hopperflow_cg INTERFACE)
add_library(hopperflow::cg ALIAS hopperflow_cg)
target_include_directories(hopperflow_cg INTERFACE include)
target_link_libraries(hopperflow_cg INTERFACE hopperflow::core)
