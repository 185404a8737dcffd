// Shared set-up of the libFuzzer harnesses (fuzz/README.md): a silent log sink, and the rule
// that bad input may only end as hopper::InputError (exit 2 in the command) or NumericalError
// (exit 3). Any other exception, crash, leak, sanitizer report or hang is a finding.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <unistd.h>

#include "core/error.hpp"
#include "core/log.hpp"

namespace hopper::fuzz {

inline void Silence() {
  SetLogSink([](LogLevel, std::string_view) {});
}

inline std::string AsText(const std::uint8_t* data, std::size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

// A per-process scratch file for parsers that read from a path; the directory is removed when
// the process exits normally (the end of a run or of a replay).
inline std::string ScratchPath(const std::string& name) {
  struct ScratchDir {
    std::filesystem::path path =
        std::filesystem::temp_directory_path() / ("hopper_fuzz_" + std::to_string(::getpid()));
    ~ScratchDir() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  };
  static const ScratchDir dir;
  std::filesystem::create_directories(dir.path);
  return (dir.path / name).string();
}

inline void WriteFile(const std::string& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Runs `parse`; the documented failures of bad input are accepted outcomes.
template <typename F>
void Expect(F&& parse) {
  try {
    parse();
  } catch (const InputError&) {
  } catch (const NumericalError&) {
  }
}

}  // namespace hopper::fuzz
