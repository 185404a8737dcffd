// hopper fit: fit the Beverloo, Janda and width laws
// Placeholder registration until the subcommand is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterFit(CLI::App& app, AppContext& context) {
  CLI::App* cmd = app.add_subcommand("fit", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper fit: not implemented yet"); });
}

}  // namespace hopper::apps
