# hopperflow::exp_loadcell — load-cell logs: read -> calibrate -> steady window -> flow rate.
add_library(hopperflow_exp_loadcell INTERFACE)
add_library(hopperflow::exp_loadcell ALIAS hopperflow_exp_loadcell)
target_include_directories(hopperflow_exp_loadcell INTERFACE include)
target_link_libraries(hopperflow_exp_loadcell INTERFACE hopperflow::core)
