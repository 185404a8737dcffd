# Tests of exp/loadcell: synthetic logs with known flow rate, malformed inputs, the shipped sample.
hopper_add_test(loadcell_flow_rate_test SOURCES flow_rate_test.cpp LIBS hopperflow::exp_loadcell GSL::gsl LABELS unit)
hopper_add_test(loadcell_log_reader_test SOURCES log_reader_test.cpp LIBS hopperflow::exp_loadcell LABELS unit)
hopper_add_test(loadcell_campaign_test SOURCES campaign_test.cpp LIBS hopperflow::exp_loadcell LABELS unit)
# Runs the hopper binary (not in the sanitizer set: it starts processes).
if(HOPPER_BUILD_APPS)
  hopper_add_test(loadcell_rate_cli_test SOURCES rate_cli_test.cpp LIBS hopperflow::core)
  hopper_test_needs_hopper(loadcell_rate_cli_test)
endif()
