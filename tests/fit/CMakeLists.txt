# Tests of fit: the law functors, the Ceres fits, the GSL cross-check, the CSV reader, the command.
hopper_add_test(fit_calibration_test SOURCES calibration_test.cpp LIBS hopperflow::fit LABELS unit)
hopper_add_test(fit_calibration_twin_test SOURCES calibration_twin_test.cpp LIBS nlohmann_json::nlohmann_json LABELS cli TIMEOUT 900)
hopper_test_needs_hopper(fit_calibration_twin_test)
hopper_add_test(fit_laws_test SOURCES laws_test.cpp LIBS hopperflow::fit LABELS unit)
hopper_add_test(fit_law_test SOURCES fit_law_test.cpp LIBS hopperflow::fit LABELS unit)
hopper_add_test(fit_gsl_cross_check_test SOURCES gsl_cross_check_test.cpp LIBS hopperflow::fit LABELS unit)
hopper_add_test(fit_cmd_test SOURCES cmd_fit_test.cpp LIBS hopperflow::fit nlohmann_json::nlohmann_json LABELS cli)
hopper_test_needs_hopper(fit_cmd_test)
