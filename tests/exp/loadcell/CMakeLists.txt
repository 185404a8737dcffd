# Tests of exp/loadcell: synthetic logs with known flow rate, malformed inputs, the shipped sample.
hopper_add_test(loadcell_flow_rate_test SOURCES flow_rate_test.cpp LIBS hopperflow::exp_loadcell GSL::gsl LABELS unit)
