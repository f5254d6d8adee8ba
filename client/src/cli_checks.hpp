#pragma once
// CLI11 checks shared by demctl's commands, for values CLI11 would otherwise bend: an
// unsigned option reads "-1" as 2^64 - 1, and an empty string passes as "not given".
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdlib>
#include <string>

namespace dem::client {

// A whole number 0 .. 2^64 - 1 written in decimal digits only (no sign).
inline CLI::Validator unsigned_digits() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        // Digits only, and no more than 2^64 - 1: a longer number used to be stored as 2^64 - 1.
        const auto first = s.find_first_not_of('0');
        const std::string digits = first == std::string::npos ? "0" : s.substr(first);
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos || digits.size() > 20 ||
            (digits.size() == 20 && digits > "18446744073709551615"))
          return "must be a whole number from 0 to 18446744073709551615, got \"" + s.substr(0, 40) + "\"";
        return {};
      },
      "UINT64");
}

// A finite number >= 0: CLI11's NonNegativeNumber lets "nan" through (every comparison
// with NaN is false), and "--snapshots nan" then meant no snapshots.
inline CLI::Validator finite_non_negative() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v) || v < 0)
          return "must be a finite number >= 0, got \"" + s.substr(0, 40) + "\"";
        return {};
      },
      "NUMBER");
}

// Not empty: "--preset ''" is a mistake, not a request for the default.
inline CLI::Validator non_empty() {
  return CLI::Validator(
      [](std::string& s) -> std::string { return s.empty() ? "must not be empty (leave the option out for the default)" : ""; },
      "TEXT");
}

}  // namespace dem::client
