#pragma once
// CLI11 checks shared by demctl's commands, for values CLI11 would otherwise bend: an
// unsigned option reads "-1" as 2^64 - 1, and an empty string passes as "not given".
#include <CLI/CLI.hpp>
#include <string>

namespace dem::client {

// A whole number 0 .. 2^64 - 1 written in decimal digits only (no sign).
inline CLI::Validator unsigned_digits() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos)
          return "must be a whole number from 0 to 18446744073709551615, got \"" + s.substr(0, 40) + "\"";
        return {};
      },
      "UINT64");
}

// Not empty: "--preset ''" is a mistake, not a request for the default.
inline CLI::Validator non_empty() {
  return CLI::Validator(
      [](std::string& s) -> std::string { return s.empty() ? "must not be empty (leave the option out for the default)" : ""; },
      "TEXT");
}

}  // namespace dem::client
