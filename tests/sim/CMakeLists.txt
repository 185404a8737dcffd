# Tests of sim: hopper_add_test(<name> SOURCES ... LIBS ... LABELS unit)
