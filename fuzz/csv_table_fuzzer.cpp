// libFuzzer harness: the CSV table reader (core/csv_read.hpp) (quoted CSV with '#' comments, as `hopper fit --data`).
#include "core/csv_read.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace hopper;
  fuzz::Silence();
  fuzz::Expect([&] {
    const CsvInput t = ParseCsvInput(fuzz::AsText(data, size), "fuzz_table.csv");
    // Touch every cell as the fit command does: column lookup and numbers.
    for (int r = 0; r < static_cast<int>(t.rows.size()); ++r)
      for (int c = 0; c < static_cast<int>(t.columns.size()); ++c)
        if (!t.IsEmpty(r, c)) (void)t.Number(r, c);
  });
  return 0;
}
