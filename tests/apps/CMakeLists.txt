# Tests that run the hopper binary as a user would (exit statuses, messages, files written).
hopper_add_test(apps_cli_test SOURCES cli_test.cpp LIBS hopperflow::core)
hopper_test_needs_hopper(apps_cli_test)
# hopper report on a synthetic study: numbers against the inputs, figure data, headless Chromium.
hopper_add_test(apps_report_test SOURCES report_test.cpp LIBS hopperflow::core hopperflow::cg hopperflow::exp_video TIMEOUT 300)
hopper_test_needs_hopper(apps_report_test)
# The flow-rate block of docs/formats.md in real sim, load-cell and video outputs.
hopper_add_test(apps_schema_test SOURCES schema_test.cpp LIBS hopperflow::core GSL::gsl)
hopper_test_needs_hopper(apps_schema_test)
