// libFuzzer harness: the scene-file parser (sim::ParseScene: TOML -> validated SI scene).
#include "fuzz_common.hpp"
#include "sim/scene/scene.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hopper::fuzz::Silence();
  hopper::fuzz::Expect([&] { hopper::sim::ParseScene(hopper::fuzz::AsText(data, size), "fuzz_scene.toml"); });
  return 0;
}
