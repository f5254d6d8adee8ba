// SHA-256 for token hashes and spec hashes: the jobs library's (OpenSSL's EVP, tested
// against the standard's vectors in tests/jobs), wrapped for the server.
#include "sha256.hpp"

#include <openssl/crypto.h>

#include "dem/jobs/sha256.hpp"

namespace dem::server {

std::array<uint8_t, 32> sha256(std::string_view data) {
  dem::jobs::Sha256 h;
  h.update(data);
  return h.finish();
}

std::string sha256_hex(std::string_view data) { return dem::jobs::sha256_hex(data); }

bool constant_time_equal(std::string_view a, std::string_view b) {
  // OpenSSL's comparison has no early exit: the time taken does not tell how much of a
  // token hash matched.
  return a.size() == b.size() && CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

}  // namespace dem::server
