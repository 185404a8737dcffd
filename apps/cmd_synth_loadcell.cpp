// hopper synth loadcell: placeholder registration until the generator is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterSynthLoadcell(CLI::App& synth, AppContext& context) {
  CLI::App* cmd = synth.add_subcommand("loadcell", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper synth loadcell: not implemented yet"); });
}

}  // namespace hopper::apps
