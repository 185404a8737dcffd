# Tests of cg: hopper_add_test(<name> SOURCES ... LIBS ... LABELS unit)
