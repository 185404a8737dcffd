# hopperflow::exp_loadcell — load-cell logs: read -> steady window -> flow rate -> campaign tables,
# and the synthetic log generator shared by the tests and `hopper synth loadcell`.
hopper_add_library(exp_loadcell SOURCES
  src/log_reader.cpp
  src/flow_rate.cpp
  src/synthetic.cpp
  src/campaign.cpp)
target_link_libraries(hopperflow_exp_loadcell PUBLIC hopperflow::core nlohmann_json::nlohmann_json PRIVATE GSL::gsl fmt::fmt)
