# Tests that run the hopper binary as a user would (exit statuses, messages, files written).
hopper_add_test(apps_cli_test SOURCES cli_test.cpp LIBS hopperflow::core)
add_dependencies(apps_cli_test hopper)
