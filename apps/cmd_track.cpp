// hopper track VIDEO: detect and track grains in a video
// Placeholder registration until the subcommand is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterTrack(CLI::App& app, AppContext& context) {
  CLI::App* cmd = app.add_subcommand("track", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper track: not implemented yet"); });
}

}  // namespace hopper::apps
