# Tests of sweep/: sweep files, case hashes and the per-configuration statistics (unit), and
# hopper sweep end to end on a 4-case sweep of the quick scene: cache reuse, a changed key,
# SIGTERM and restart, mpirun -np 3, the Slurm array and --collect, hopper fit width.
hopper_add_test(sweep_plan_test SOURCES sweep_plan_test.cpp LIBS hopperflow::sweep hopperflow::exp_loadcell LABELS unit)
hopper_add_test(sweep_cli_test SOURCES sweep_cli_test.cpp LIBS hopperflow::sweep hopperflow::fit TIMEOUT 1500)
hopper_test_needs_hopper(sweep_cli_test)
# The speed-against-error study: its analysis on synthetic results (unit) and hopper study
# speed-error end to end on a tiny scene (cache, outputs, a planted bias found).
hopper_add_test(speed_error_test SOURCES speed_error_test.cpp LIBS hopperflow::sweep LABELS unit)
hopper_add_test(study_cli_test SOURCES study_cli_test.cpp LIBS hopperflow::fit fmt::fmt TIMEOUT 600)
hopper_test_needs_hopper(study_cli_test)
