# hopperflow::exp_loadcell — load-cell logs: read -> steady window -> flow rate -> campaign tables,
# and the synthetic log generator shared by the tests and `hopper synth loadcell`.
add_library(hopperflow_exp_loadcell STATIC
  src/log_reader.cpp
  src/flow_rate.cpp
  src/synthetic.cpp
  src/campaign.cpp)
add_library(hopperflow::exp_loadcell ALIAS hopperflow_exp_loadcell)
target_include_directories(hopperflow_exp_loadcell PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(hopperflow_exp_loadcell PUBLIC hopperflow::core nlohmann_json::nlohmann_json PRIVATE GSL::gsl fmt::fmt)
