# Tests that run the hopper binary as a user would (exit statuses, messages, files written).
hopper_add_test(apps_cli_test SOURCES cli_test.cpp LIBS hopperflow::core)
add_dependencies(apps_cli_test hopper)
# hopper report on a synthetic study: numbers against the inputs, figure data, headless Chromium.
hopper_add_test(apps_report_test SOURCES report_test.cpp LIBS hopperflow::core hopperflow::cg TIMEOUT 300)
add_dependencies(apps_report_test hopper)
