# Tests of the hopper scene layer (scene files, statistics, filling (lattice, pour, deposit), re-injection
# (pile surface, periodic), hexagonal order, clogging,
# H5MD output, hopper sim on the command line).
hopper_add_test(scene_parse_test SOURCES scene_parse_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(scene_flow_stats_test SOURCES scene_flow_stats_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(scene_grains_test SOURCES scene_grains_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(scene_hopper_test SOURCES scene_hopper_test.cpp LIBS hopperflow::sim LABELS slow)
hopper_add_test(scene_cli_test SOURCES scene_cli_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_test_needs_hopper(scene_cli_test)
hopper_add_test(scene_fields_test SOURCES scene_fields_test.cpp LIBS hopperflow::sim LABELS slow)
hopper_test_needs_hopper(scene_fields_test)
hopper_add_test(scene_grains_file_test SOURCES scene_grains_file_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_test_needs_hopper(scene_grains_file_test)
hopper_add_test(scene_reinject_test SOURCES scene_reinject_test.cpp LIBS hopperflow::sim LABELS slow)
hopper_add_test(checkpoint_state_test SOURCES checkpoint_state_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(checkpoint_test SOURCES checkpoint_test.cpp LIBS hopperflow::sim LABELS slow)
hopper_test_needs_hopper(checkpoint_test)
hopper_add_test(scene_pour_test SOURCES scene_pour_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_add_test(scene_reliability_test SOURCES scene_reliability_test.cpp LIBS hopperflow::sim LABELS unit)
hopper_test_needs_hopper(scene_reliability_test)
# The stability suite (ctest -L stability): hard cases, each cut to the shortest run that shows it.
hopper_add_test(stability_test SOURCES stability_test.cpp LIBS hopperflow::sim LABELS stability TIMEOUT 300)
hopper_test_needs_hopper(stability_test)
# The canonical scene text (sim::SceneToToml): round trips and every key the parser asks for.
hopper_add_test(scene_toml_test SOURCES scene_toml_test.cpp LIBS hopperflow::sim LABELS unit)
