// The hopper command: one binary, one file per subcommand (cmd_<name>.cpp), each with its own
// options struct and a Register function called from main.cpp. A subcommand's callback does its
// work and sets context.exit_status; InputError / NumericalError thrown from it are turned into
// exit statuses 2 / 3 by main.cpp, with the message on stderr.
#pragma once

#include <CLI/CLI.hpp>

namespace hopper::apps {

struct AppContext {
  int exit_status = 0;  // set by a subcommand that finishes with a non-fatal problem (e.g. 2: a file skipped)
  bool quiet = false;   // --quiet: no progress, warnings only
  bool verbose = false; // --verbose: debug messages
};

void RegisterSim(CLI::App& app, AppContext& context);     // cmd_sim.cpp:   hopper sim SCENE.toml
void RegisterBench(CLI::App& app, AppContext& context);   // cmd_bench.cpp: hopper bench
void RegisterSweep(CLI::App& app, AppContext& context);   // cmd_sweep.cpp: hopper sweep SWEEP.toml
void RegisterStudy(CLI::App& app, AppContext& context);   // cmd_study.cpp: hopper study speed-error SCENE
void RegisterRate(CLI::App& app, AppContext& context);    // cmd_rate.cpp:  hopper rate (load-cell logs -> Q)
void RegisterFit(CLI::App& app, AppContext& context);     // cmd_fit.cpp:   hopper fit beverloo|janda|width|...
void RegisterTrack(CLI::App& app, AppContext& context);   // cmd_track.cpp: hopper track VIDEO
void RegisterReport(CLI::App& app, AppContext& context);  // cmd_report.cpp: hopper report (HTML page)
void RegisterCalibrate(CLI::App& app, AppContext& context);  // cmd_calibrate.cpp: hopper calibrate FILE.toml
// hopper synth loadcell|video: generators of synthetic data with known truth.
void RegisterSynthLoadcell(CLI::App& synth, AppContext& context);  // cmd_synth_loadcell.cpp
void RegisterSynthVideo(CLI::App& synth, AppContext& context);     // cmd_synth_video.cpp

}  // namespace hopper::apps
