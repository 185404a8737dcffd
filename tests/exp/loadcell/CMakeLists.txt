# Tests of exp/loadcell: hopper_add_test(<name> SOURCES ... LIBS ... LABELS unit)
