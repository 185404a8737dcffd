// hopper — the command line of hopperflow. Subcommands live in cmd_<name>.cpp.
// Exit statuses: 0 ok, 2 bad usage or input, 3 numerical failure.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/provenance.hpp"

int main(int argc, char** argv) {
  using namespace hopper;
  SetCommandLine(argc, argv);
  apps::AppContext context;

  CLI::App app{
      "hopperflow: DEM simulation and laboratory data of dense granular flow through a quasi-2D hopper.\n"
      "Exit status: 0 ok, 2 bad usage or input, 3 numerical failure."};
  app.set_version_flag("--version", VersionText());
  app.add_flag("-q,--quiet", context.quiet, "no progress display; only warnings and errors on stderr");
  app.add_flag("-v,--verbose", context.verbose, "debug messages on stderr");
  app.require_subcommand(1);
  app.fallthrough();  // global flags are accepted after the subcommand too

  apps::RegisterSim(app, context);
  apps::RegisterBench(app, context);
  apps::RegisterSweep(app, context);
  apps::RegisterStudy(app, context);
  apps::RegisterRate(app, context);
  apps::RegisterFit(app, context);
  apps::RegisterTrack(app, context);
  apps::RegisterReport(app, context);
  apps::RegisterCalibrate(app, context);
  CLI::App* synth = app.add_subcommand("synth", "generate synthetic data with known truth");
  synth->require_subcommand(1);
  apps::RegisterSynthLoadcell(*synth, context);
  apps::RegisterSynthVideo(*synth, context);

  // Set log threshold before any subcommand callback runs.
  app.parse_complete_callback([&] {
    SetLogThreshold(context.verbose ? LogLevel::kDebug : (context.quiet ? LogLevel::kWarning : LogLevel::kInfo));
  });

  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitBadInput;
  } catch (const InputError& e) {
    std::fprintf(stderr, "hopper: error: %s\n", e.what());
    return kExitBadInput;
  } catch (const NumericalError& e) {
    std::fprintf(stderr, "hopper: numerical failure: %s\n", e.what());
    return kExitNumerical;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hopper: internal error: %s\n", e.what());
    return 1;
  }
  return context.exit_status;
}
