# hopperflow::fit — flow laws, Ceres fits with uncertainties, calibration.
add_library(hopperflow_fit INTERFACE)
add_library(hopperflow::fit ALIAS hopperflow_fit)
target_include_directories(hopperflow_fit INTERFACE include)
target_link_libraries(hopperflow_fit INTERFACE hopperflow::core)
