# The hopper command. One file per subcommand; each area lists its own files on its own line.
set(HOPPER_APP_SOURCES_CORE main.cpp progress.cpp)
set(HOPPER_APP_SOURCES_SIM cmd_sim.cpp cmd_bench.cpp throughput.cpp)
set(HOPPER_APP_SOURCES_SWEEP cmd_sweep.cpp cmd_study.cpp speed_error_note.cpp)
set(HOPPER_APP_SOURCES_LOADCELL cmd_rate.cpp cmd_synth_loadcell.cpp)
set(HOPPER_APP_SOURCES_FIT cmd_fit.cpp)
set(HOPPER_APP_SOURCES_CALIBRATE cmd_calibrate.cpp)
set(HOPPER_APP_SOURCES_VIDEO cmd_track.cpp cmd_synth_video.cpp)
set(HOPPER_APP_SOURCES_REPORT cmd_report.cpp report/report_inputs.cpp report/figure_builder.cpp report/report_figures.cpp report/report_figures_more.cpp report/report_html.cpp)

add_executable(hopper
  ${HOPPER_APP_SOURCES_CORE} ${HOPPER_APP_SOURCES_SIM} ${HOPPER_APP_SOURCES_SWEEP} ${HOPPER_APP_SOURCES_LOADCELL}
  ${HOPPER_APP_SOURCES_FIT} ${HOPPER_APP_SOURCES_VIDEO} ${HOPPER_APP_SOURCES_REPORT} ${HOPPER_APP_SOURCES_CALIBRATE})
target_include_directories(hopper PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hopper PRIVATE hopperflow::core hopperflow::cg hopperflow::sim hopperflow::sweep hopperflow::exp hopperflow::fit CLI11::CLI11)
# hopper sim's "predicted error" line reads the speed-error studies shipped in the source tree
# (docs/speed-vs-error.md); $HOPPER_SPEED_STUDIES overrides the folder.
set_source_files_properties(speed_error_note.cpp PROPERTIES COMPILE_DEFINITIONS
  "HOPPER_SPEED_STUDIES_DIR=\"${CMAKE_SOURCE_DIR}/data_samples/speed_error\"")
