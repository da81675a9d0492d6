#include "robustcap/live/osc.h"

#include <cstring>

namespace robustcap::live {

void OscWriter::clear() noexcept {
  size_ = 0;
  in_bundle_ = false;
  overflowed_ = false;
}

bool OscWriter::reserve(std::size_t n) noexcept {
  if (overflowed_ || size_ + n > buffer_.size()) {
    overflowed_ = true;
    return false;
  }
  return true;
}

void OscWriter::put_u32(std::uint32_t v) noexcept {
  if (!reserve(4)) return;
  buffer_[size_++] = static_cast<std::uint8_t>(v >> 24);
  buffer_[size_++] = static_cast<std::uint8_t>(v >> 16);
  buffer_[size_++] = static_cast<std::uint8_t>(v >> 8);
  buffer_[size_++] = static_cast<std::uint8_t>(v);
}

void OscWriter::put_padded_string(std::string_view s) noexcept {
  // The string, a terminating NUL, then NULs up to a multiple of 4.
  const std::size_t padded = (s.size() + 4) & ~std::size_t{3};
  if (!reserve(padded)) return;
  std::memcpy(buffer_.data() + size_, s.data(), s.size());
  std::memset(buffer_.data() + size_ + s.size(), 0, padded - s.size());
  size_ += padded;
}

void OscWriter::begin_bundle(std::uint64_t time_tag) noexcept {
  clear();
  put_padded_string("#bundle");
  put_u32(static_cast<std::uint32_t>(time_tag >> 32));
  put_u32(static_cast<std::uint32_t>(time_tag));
  in_bundle_ = true;
}

void OscWriter::begin_message(std::string_view address, std::string_view types) noexcept {
  if (in_bundle_) {
    message_start_ = size_;
    put_u32(0);  // size, filled by end_message
  }
  put_padded_string(address);
  if (!reserve(types.size() + 1)) return;
  // ',' + tags, NUL-padded.
  const std::size_t padded = (types.size() + 1 + 4) & ~std::size_t{3};
  if (!reserve(padded)) return;
  buffer_[size_] = ',';
  std::memcpy(buffer_.data() + size_ + 1, types.data(), types.size());
  std::memset(buffer_.data() + size_ + 1 + types.size(), 0, padded - 1 - types.size());
  size_ += padded;
}

void OscWriter::add_int(std::int32_t v) noexcept { put_u32(static_cast<std::uint32_t>(v)); }

void OscWriter::add_float(float v) noexcept {
  std::uint32_t u;
  std::memcpy(&u, &v, 4);
  put_u32(u);
}

void OscWriter::add_string(std::string_view s) noexcept { put_padded_string(s); }

void OscWriter::end_message() noexcept {
  if (!in_bundle_ || overflowed_) return;
  const std::uint32_t n = static_cast<std::uint32_t>(size_ - message_start_ - 4);
  buffer_[message_start_] = static_cast<std::uint8_t>(n >> 24);
  buffer_[message_start_ + 1] = static_cast<std::uint8_t>(n >> 16);
  buffer_[message_start_ + 2] = static_cast<std::uint8_t>(n >> 8);
  buffer_[message_start_ + 3] = static_cast<std::uint8_t>(n);
}

}  // namespace robustcap::live
