# Tests that run the hopper binary as a user would (exit statuses, messages, files written).
hopper_add_test(apps_cli_test SOURCES cli_test.cpp LIBS hopperflow::core)
hopper_test_needs_hopper(apps_cli_test)
