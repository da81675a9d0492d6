#pragma once
// Private read-only view of an in-memory zip archive (libzip), shared by the .npz and torch.save
// readers. Every error names the archive and, when reading, the entry.
#include <cstdint>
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

 private:
  std::string name_;
  std::uint64_t archive_size_ = 0;
  struct zip* archive_ = nullptr;
  std::vector<std::string> names_;
};

}  // namespace robustcap::io::detail
