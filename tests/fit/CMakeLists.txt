# Tests of fit: hopper_add_test(<name> SOURCES ... LIBS ... LABELS unit)
