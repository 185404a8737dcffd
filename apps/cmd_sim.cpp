// hopper sim SCENE.toml: run the DEM simulation of a scene
// Placeholder registration until the subcommand is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterSim(CLI::App& app, AppContext& context) {
  CLI::App* cmd = app.add_subcommand("sim", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper sim: not implemented yet"); });
}

}  // namespace hopper::apps
