#pragma once
// A small OSC 1.0 encoder (what the VMC protocol rides on): messages and one-level bundles written
// into a buffer reserved once, big-endian, every field padded to 4 bytes. Writing never allocates
// after construction; a message that does not fit sets overflowed() and is not written.
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

namespace robustcap::live {

class OscWriter {
 public:
  explicit OscWriter(std::size_t capacity_bytes = 16384) : buffer_(capacity_bytes) {}

  void clear() noexcept;
  // "#bundle", time tag (1 = "immediately"); the messages that follow are its elements.
  void begin_bundle(std::uint64_t time_tag = 1) noexcept;
  // Starts a message: `types` are the OSC type tags without the leading ',' ("sfffffff").
  void begin_message(std::string_view address, std::string_view types) noexcept;
  void add_int(std::int32_t v) noexcept;
  void add_float(float v) noexcept;
  void add_string(std::string_view s) noexcept;
  // Ends the message (inside a bundle: writes its size prefix).
  void end_message() noexcept;

  std::span<const std::uint8_t> bytes() const noexcept { return {buffer_.data(), size_}; }
  bool overflowed() const noexcept { return overflowed_; }

 private:
  bool reserve(std::size_t n) noexcept;
  void put_u32(std::uint32_t v) noexcept;
  void put_padded_string(std::string_view s) noexcept;
  std::vector<std::uint8_t> buffer_;
  std::size_t size_ = 0;
  std::size_t message_start_ = 0;  // where the current bundle element's size prefix is
  bool in_bundle_ = false;
  bool overflowed_ = false;
};

}  // namespace robustcap::live
