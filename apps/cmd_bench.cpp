// hopper bench: particle-steps per second of the DEM solver
// Placeholder registration until the subcommand is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterBench(CLI::App& app, AppContext& context) {
  CLI::App* cmd = app.add_subcommand("bench", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper bench: not implemented yet"); });
}

}  // namespace hopper::apps
