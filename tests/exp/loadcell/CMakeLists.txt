# Tests of exp/loadcell: synthetic logs with known flow rate, malformed inputs, the shipped sample.
hopper_add_test(loadcell_flow_rate_test SOURCES flow_rate_test.cpp LIBS hopperflow::exp_loadcell GSL::gsl LABELS unit)
hopper_add_test(loadcell_log_reader_test SOURCES log_reader_test.cpp LIBS hopperflow::exp_loadcell LABELS unit)
hopper_add_test(loadcell_campaign_test SOURCES campaign_test.cpp LIBS hopperflow::exp_loadcell LABELS unit)
