#pragma once
// Little-endian loads and stores of trivially copyable values (the byte order of every binary
// format robustcap writes: packets, recordings, pose frames), correct whatever the host's order.
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <utility>

namespace robustcap {

template <typename T>
T load_le(const std::uint8_t* p) noexcept {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, p, sizeof(T));
  if constexpr (std::endian::native == std::endian::big)
    for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

template <typename T>
void store_le(std::uint8_t* p, T v) noexcept {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if constexpr (std::endian::native == std::endian::big)
    for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
  std::memcpy(p, b, sizeof(T));
}

}  // namespace robustcap
