// hopper synth video: placeholder registration until the generator is implemented.
#include "commands.hpp"
#include "core/error.hpp"

namespace hopper::apps {

void RegisterSynthVideo(CLI::App& synth, AppContext& context) {
  CLI::App* cmd = synth.add_subcommand("video", "(not implemented yet)");
  cmd->callback([] { throw InputError("hopper synth video: not implemented yet"); });
}

}  // namespace hopper::apps
