#pragma once
// Private helpers for the line-oriented text formats (BVH, ASF, AMC): splitting into lines (LF or
// CRLF), whitespace tokens, and number parsing whose errors name the file and line.
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/base/error.h"

namespace robustcap::io::detail {

// Lines without their terminators; a trailing '\r' is dropped (CRLF files).
inline std::vector<std::string_view> split_lines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    if (end == text.size()) break;
    start = end + 1;
  }
  return lines;
}

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

inline std::vector<std::string_view> split_tokens(std::string_view line) {
  std::vector<std::string_view> tokens;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_space(line[i])) ++i;
    std::size_t j = i;
    while (j < line.size() && !is_space(line[j])) ++j;
    if (j > i) tokens.push_back(line.substr(i, j - i));
    i = j;
  }
  return tokens;
}

inline std::string where(std::string_view source, int line_number) {
  return std::string(source) + ":" + std::to_string(line_number);
}

// Parses a whole token as a finite double. Throws kFormat for non-numbers, kValue for NaN/inf.
inline double parse_number(std::string_view token, std::string_view source, int line_number, std::string_view what) {
  double value = 0;
  const char* first = token.data();
  const char* last = token.data() + token.size();
  if (first != last && *first == '+') ++first;  // from_chars rejects a leading '+'
  auto [ptr, ec] = std::from_chars(first, last, value);
  if (ec == std::errc::result_out_of_range) {
    throw Error(ErrorKind::kValue, where(source, line_number) + ": " + std::string(what) +
                                       " is out of range, got '" + std::string(token) + "'");
  }
  if (ec != std::errc() || ptr != last) {
    throw Error(ErrorKind::kFormat, where(source, line_number) + ": expected a number for " + std::string(what) +
                                        ", got '" + std::string(token) + "'");
  }
  if (!std::isfinite(value)) {
    throw Error(ErrorKind::kValue, where(source, line_number) + ": expected a finite number for " +
                                       std::string(what) + ", got '" + std::string(token) + "'");
  }
  return value;
}

inline bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    char x = a[i], y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

// The whole file; throws kIo naming the path when it cannot be read.
inline std::string read_text_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorKind::kIo, path.string() + ": cannot open for reading");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw Error(ErrorKind::kIo, path.string() + ": read failed");
  return text;
}

inline void write_text_file(const std::filesystem::path& path, std::string_view text) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw Error(ErrorKind::kIo, path.string() + ": cannot open for writing");
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  if (!out) throw Error(ErrorKind::kIo, path.string() + ": write failed");
}

}  // namespace robustcap::io::detail
