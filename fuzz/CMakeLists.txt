# libFuzzer harnesses of the input parsers (fuzz/README.md). Configured with clang and
# -DHOPPER_BUILD_FUZZERS=ON, which instruments every library (fuzzer-no-link + ASan + UBSan).
set(HOPPER_FUZZERS scene loadcell_log manifest csv_table track_config grains_h5)
set(scene_LIBS hopperflow::sim)
set(loadcell_log_LIBS hopperflow::exp_loadcell)
set(manifest_LIBS hopperflow::exp_loadcell)
set(csv_table_LIBS hopperflow::fit)
set(track_config_LIBS hopperflow::exp_video)
set(grains_h5_LIBS hopperflow::sim)
set(HOPPER_FUZZ_TARGETS "")
foreach(name ${HOPPER_FUZZERS})
  list(APPEND HOPPER_FUZZ_TARGETS fuzz_${name})
  add_executable(fuzz_${name} ${name}_fuzzer.cpp)
  target_link_libraries(fuzz_${name} PRIVATE ${${name}_LIBS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
set(HOPPER_FUZZ_TARGETS ${HOPPER_FUZZ_TARGETS} PARENT_SCOPE)
# `fuzz/run.sh BUILD_DIR SECONDS` runs each harness over its committed corpus and regressions.
