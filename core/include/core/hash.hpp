// SHA-256 digests (OpenSSL's EVP interface), as lowercase hex: content keys of the sweep run
// cache and the input-file fingerprints of reports and provenance.
//
//   std::string key = hopper::Sha256Hex(effective_scene_text);     // 64 hex characters
//   std::string fp  = hopper::Sha256FileHex("data/lc_r1.csv");      // InputError if unreadable
#pragma once

#include <string>
#include <string_view>

namespace hopper {

std::string Sha256Hex(std::string_view data);
// Digest of a file's bytes, read in blocks; InputError naming the file when it cannot be read.
std::string Sha256FileHex(const std::string& path);

}  // namespace hopper
