#pragma once
// SHA-256 (OpenSSL, through the jobs library) for token hashes, and a constant-time compare.
#include <array>
#include <cstdint>
#include <string>
#include <string_view>

namespace dem::server {

std::array<uint8_t, 32> sha256(std::string_view data);
std::string sha256_hex(std::string_view data);

// Compares two strings in time that depends only on their lengths.
bool constant_time_equal(std::string_view a, std::string_view b);

}  // namespace dem::server
