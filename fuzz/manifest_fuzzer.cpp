// libFuzzer harness: the campaign manifest reader (TOML form when the input starts with '#' or
// '[', else the CSV form), through a scratch file as `hopper rate --manifest` reads it.
#include "exp/loadcell/campaign.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace hopper;
  fuzz::Silence();
  const std::string text = fuzz::AsText(data, size);
  const bool toml = !text.empty() && (text[0] == '#' || text[0] == '[');
  static const std::string toml_path = fuzz::ScratchPath("manifest.toml");
  static const std::string csv_path = fuzz::ScratchPath("manifest.csv");
  const std::string& path = toml ? toml_path : csv_path;
  fuzz::WriteFile(path, text);
  fuzz::Expect([&] { loadcell::ReadManifest(path, loadcell::ReadOptions{}); });
  return 0;
}
