# Tests of exp/video: synthetic frames and tracks with exact truth (exp/video/synthetic.hpp).
hopper_add_test(video_locate_test SOURCES locate_test.cpp LIBS hopperflow::exp_video LABELS unit)
hopper_add_test(video_link_test SOURCES link_test.cpp LIBS hopperflow::exp_video LABELS unit)
hopper_add_test(video_analyse_test SOURCES analyse_test.cpp LIBS hopperflow::exp_video LABELS unit)
hopper_add_test(video_io_test SOURCES io_test.cpp LIBS hopperflow::exp_video LABELS unit)
hopper_add_test(video_cli_test SOURCES cli_test.cpp LIBS hopperflow::exp_video)
add_dependencies(video_cli_test hopper)
hopper_add_test(video_trajectory_test SOURCES trajectory_test.cpp LIBS hopperflow::exp_video hopperflow::sim LABELS unit)
