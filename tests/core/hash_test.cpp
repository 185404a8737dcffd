// SHA-256 against the FIPS 180-2 example digests, and the file digest against the string digest.
#include "core/hash.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "core/error.hpp"

namespace hopper {
namespace {

TEST(Sha256, FipsExampleVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256, FileDigestEqualsStringDigestAcrossReadBlocks) {
  const std::string text(200000, 'a');  // "a" x 200000 spans several 64 KiB read blocks
  const auto path = std::filesystem::temp_directory_path() / "hopper_hash_test.bin";
  { std::ofstream(path, std::ios::binary) << text; }
  EXPECT_EQ(Sha256FileHex(path.string()), Sha256Hex(text));
  std::filesystem::remove(path);
}

TEST(Sha256, MissingFileIsAnInputErrorNamingIt) {
  try {
    Sha256FileHex("/nonexistent/hopper_hash_input.csv");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("hopper_hash_input.csv"), std::string::npos);
  }
}

}  // namespace
}  // namespace hopper
