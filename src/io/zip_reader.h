#pragma once
// Private read-only view of an in-memory zip archive (libzip), shared by the .npz and torch.save
// readers. Every error names the archive and, when reading, the entry.
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

struct zip;

namespace robustcap::io::detail {

class ZipReader {
 public:
  // `bytes` must outlive the reader. Throws kFormat when the bytes are not a consistent zip archive.
  ZipReader(std::span<const std::uint8_t> bytes, std::string_view name);
  ~ZipReader();
  ZipReader(const ZipReader&) = delete;
  ZipReader& operator=(const ZipReader&) = delete;

  std::size_t entry_count() const noexcept { return names_.size(); }
  const std::string& entry_name(std::size_t index) const { return names_.at(index); }
  // Index of the entry with this exact name, or -1.
  std::int64_t find(std::string_view entry) const noexcept;
  // The decompressed entry; throws kFormat on CRC / inflate errors or a size that does not fit the
  // archive.
  std::vector<std::uint8_t> read(std::size_t index) const;
  // The entry's bytes in place (a span of the archive's bytes) when it is stored uncompressed, as
  // torch.save writes its storages; nullopt when it is compressed (read() it) or its local header
  // cannot be located. The bytes are not checked yet: check_crc() them before trusting them.
  std::optional<std::span<const std::uint8_t>> stored_bytes(std::size_t index) const;
  // Throws kFormat naming the archive and the entry when `bytes` do not have the entry's CRC-32.
  void check_crc(std::size_t index, std::span<const std::uint8_t> bytes) const;

 private:
  // Where each entry's local header starts, from the central directory (libzip does not say).
  void locate_local_headers() const;

  std::string name_;
  std::span<const std::uint8_t> bytes_;
  std::uint64_t archive_size_ = 0;
  struct zip* archive_ = nullptr;
  std::vector<std::string> names_;
  mutable bool located_ = false;
  mutable std::vector<std::uint64_t> local_header_;  // by entry index; UINT64_MAX when unknown
};

}  // namespace robustcap::io::detail
