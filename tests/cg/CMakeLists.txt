# Tests of cg: kernels, coarse-grained fields against hand derivations, outlet profiles and the
# transition height on synthetic fields with known answers, HDF5 round trip.
hopper_add_test(cg_kernel_test SOURCES kernel_test.cpp LIBS hopperflow::cg LABELS unit)
hopper_add_test(cg_fields_test SOURCES coarse_graining_test.cpp LIBS hopperflow::cg LABELS unit)
hopper_add_test(cg_profiles_test SOURCES profiles_test.cpp LIBS hopperflow::cg LABELS unit)
hopper_add_test(cg_fields_io_test SOURCES fields_io_test.cpp LIBS hopperflow::cg LABELS unit)
hopper_add_test(cg_profile_io_test SOURCES profile_io_test.cpp LIBS hopperflow::cg LABELS unit)
