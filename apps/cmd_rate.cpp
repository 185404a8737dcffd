// hopper rate: load-cell logs to flow rates with uncertainties
// Placeholder registration until the subcommand is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterRate(CLI::App& app, AppContext& context) {
  CLI::App* cmd = app.add_subcommand("rate", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper rate: not implemented yet"); });
}

}  // namespace hopper::apps
