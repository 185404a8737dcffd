hopper_add_test(core_config_test SOURCES config_test.cpp LIBS hopperflow::core LABELS unit)
hopper_add_test(core_h5_test SOURCES h5_test.cpp LIBS hopperflow::core LABELS unit)
hopper_add_test(core_output_test SOURCES output_test.cpp LIBS hopperflow::core LABELS unit)
hopper_add_test(core_hash_test SOURCES hash_test.cpp LIBS hopperflow::core LABELS unit)
