// libFuzzer harness: the load-cell log reader (delimiter/decimal detection, header units,
// numbers, gaps), with the default options and with explicit ones chosen by the first byte.
#include "exp/loadcell/log_reader.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace hopper;
  fuzz::Silence();
  loadcell::ReadOptions options;
  options.min_samples = 5;
  if (size > 0) {
    const std::uint8_t b = data[0];
    static const char kDelims[] = {0, ',', ';', '\t', ' '};
    options.delimiter = kDelims[b % 5];
    options.decimal = (b >> 3) % 3 == 0 ? 0 : ((b >> 3) % 3 == 1 ? '.' : ',');
    options.has_header = (b & 0x40) == 0;
    if (b & 0x80) {
      options.time_unit = "ms";
      options.mass_unit = "g";
    }
  }
  std::string why;
  if (!options.Validate(&why)) return 0;
  fuzz::Expect([&] { loadcell::ParseLoadcellLog(fuzz::AsText(data, size), "fuzz_log.csv", options); });
  return 0;
}
