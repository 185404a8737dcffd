# hopperflow::exp — laboratory data: the load cell (exp/loadcell) and video (exp/video).
# Each stage is its own library; hopperflow::exp links both.
add_subdirectory(loadcell)
add_subdirectory(video)
add_library(hopperflow_exp INTERFACE)
add_library(hopperflow::exp ALIAS hopperflow_exp)
target_link_libraries(hopperflow_exp INTERFACE hopperflow::exp_loadcell hopperflow::exp_video)
