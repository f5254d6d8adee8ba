#pragma once
// SHA-256 through OpenSSL's EVP interface: the spec hash is a cache key and token hashes
// guard the service, so both use the standard function from a maintained library.
// Tested against the FIPS 180-2 appendix B vectors (tests/jobs/test_sha256.cpp).
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

struct evp_md_ctx_st;  // OpenSSL's EVP_MD_CTX, kept out of this header

namespace dem::jobs {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void update(std::string_view data);
  // Finishes the hash and returns the 32-byte digest; the object must not be updated
  // afterwards.
  std::array<std::uint8_t, 32> finish();

 private:
  evp_md_ctx_st* ctx_;
};

// Lower-case hex of the SHA-256 of `data`.
std::string sha256_hex(std::string_view data);

}  // namespace dem::jobs
