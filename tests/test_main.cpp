// Shared main of every test executable: prints the seed (HOPPER_TEST_SEED, default 20261212)
// so that a failing randomised test can be rerun, and routes library log messages to stderr
// with a "[log]" prefix so they show up beside the failing assertion.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

#include "core/log.hpp"
#include "test_util.hpp"

namespace hopper::test {
std::uint64_t Seed() {
  static const std::uint64_t seed = [] {
    const char* env = std::getenv("HOPPER_TEST_SEED");
    return env ? std::strtoull(env, nullptr, 10) : 20261212ull;
  }();
  return seed;
}
}  // namespace hopper::test

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  std::fprintf(stderr, "test seed: %llu (set HOPPER_TEST_SEED to change)\n",
               static_cast<unsigned long long>(hopper::test::Seed()));
  hopper::SetLogSink([](hopper::LogLevel level, std::string_view message) {
    std::fprintf(stderr, "[log %s] %.*s\n", hopper::ToString(level), static_cast<int>(message.size()), message.data());
  });
  return RUN_ALL_TESTS();
}
