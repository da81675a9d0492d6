#pragma once
// Private helpers shared by the io readers: little-endian appends, whole-file reads, float16/bfloat16
// conversion and UTF-8 <-> code point conversion. Not part of the public API.
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/base/little_endian.h"

namespace robustcap::io::detail {

// Every format handled here stores little-endian data (base/little_endian.h reads it on any host).
using robustcap::load_le;

// Appends `value`, little-endian.
template <typename T>
void store_le(std::vector<std::uint8_t>& out, T value) {
  std::uint8_t bytes[sizeof(T)];
  robustcap::store_le(bytes, value);
  out.insert(out.end(), bytes, bytes + sizeof(T));
}

// The whole file; throws kIo naming the path when it cannot be opened or read.
std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path);
// Writes all bytes; throws kIo naming the path.
void write_file_bytes(const std::filesystem::path& path, std::span<const std::uint8_t> bytes);

// IEEE half / bfloat16 bit patterns to float (exact: every such value is representable).
float half_to_float(std::uint16_t bits) noexcept;
inline float bfloat16_to_float(std::uint16_t bits) noexcept {
  const std::uint32_t word = static_cast<std::uint32_t>(bits) << 16;
  float value;
  std::memcpy(&value, &word, sizeof(value));
  return value;
}

// float to the nearest bfloat16 (ties to even; a NaN stays a quiet NaN).
inline std::uint16_t float_to_bfloat16(float value) noexcept {
  std::uint32_t word;
  std::memcpy(&word, &value, sizeof(word));
  if ((word & 0x7fffffffu) > 0x7f800000u) return static_cast<std::uint16_t>((word >> 16) | 0x0040u);
  word += 0x7fffu + ((word >> 16) & 1u);
  return static_cast<std::uint16_t>(word >> 16);
}

// UTF-8 -> code points; throws kValue naming `what` on malformed input.
std::u32string utf8_to_code_points(std::string_view utf8, std::string_view what);
// Code points -> UTF-8; throws kValue naming `what` for values beyond U+10FFFF or surrogates.
std::string code_points_to_utf8(std::u32string_view code_points, std::string_view what);

// Checked a * b for sizes; false on overflow.
bool checked_mul(std::uint64_t a, std::uint64_t b, std::uint64_t& out) noexcept;

}  // namespace robustcap::io::detail
