# hopperflow::exp_video — video: preprocess -> locate -> link -> analyse (fields, flow rate).
add_library(hopperflow_exp_video INTERFACE)
add_library(hopperflow::exp_video ALIAS hopperflow_exp_video)
target_include_directories(hopperflow_exp_video INTERFACE include)
target_link_libraries(hopperflow_exp_video INTERFACE hopperflow::core hopperflow::cg)
