#pragma once
// Checks on text that arrives from users (CSV files, owners, tags, notes) before it is
// stored or printed: valid UTF-8, and no characters that act on a terminal instead of
// showing (C0/C1 controls, DEL, bidirectional overrides that reorder what a reader sees).
#include <cstddef>
#include <optional>
#include <string_view>

namespace dem::text {

// Length of the UTF-8 sequence starting at s[i] and its code point; 0 when it is not a
// well-formed sequence (truncated, overlong, a surrogate or above U+10FFFF).
inline std::size_t utf8_sequence(std::string_view s, std::size_t i, char32_t& cp) {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[i + k]); };
  const unsigned char c = b(0);
  std::size_t len = 0;
  if (c < 0x80) {
    cp = c;
    return 1;
  }
  if ((c >> 5) == 0x6) len = 2, cp = c & 0x1F;
  else if ((c >> 4) == 0xE) len = 3, cp = c & 0x0F;
  else if ((c >> 3) == 0x1E) len = 4, cp = c & 0x07;
  else return 0;
  if (i + len > s.size()) return 0;
  for (std::size_t k = 1; k < len; ++k) {
    if ((b(k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (b(k) & 0x3F);
  }
  static constexpr char32_t kMin[] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < kMin[len] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return len;
}

// Byte offset of the first byte that is not part of well-formed UTF-8, if any.
inline std::optional<std::size_t> first_invalid_utf8(std::string_view s) {
  for (std::size_t i = 0; i < s.size();) {
    char32_t cp = 0;
    const std::size_t len = utf8_sequence(s, i, cp);
    if (len == 0) return i;
    i += len;
  }
  return std::nullopt;
}

// A code point that changes the terminal or the reading order rather than showing.
inline bool is_control(char32_t cp) {
  return cp < 0x20 || cp == 0x7F || (cp >= 0x80 && cp <= 0x9F) || (cp >= 0x202A && cp <= 0x202E) ||
         (cp >= 0x2066 && cp <= 0x2069) || cp == 0x200E || cp == 0x200F || cp == 0x061C;
}

// Byte offset of the first control character (tab allowed where `allow_tab`), or of the
// first invalid UTF-8 byte.
inline std::optional<std::size_t> first_unprintable(std::string_view s, bool allow_tab = false) {
  for (std::size_t i = 0; i < s.size();) {
    char32_t cp = 0;
    const std::size_t len = utf8_sequence(s, i, cp);
    if (len == 0 || (is_control(cp) && !(allow_tab && cp == '\t'))) return i;
    i += len;
  }
  return std::nullopt;
}

inline bool is_printable(std::string_view s) { return !first_unprintable(s).has_value(); }

}  // namespace dem::text
