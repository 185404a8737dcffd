# Tests of exp/video: hopper_add_test(<name> SOURCES ... LIBS ... LABELS unit)
