#pragma once
// Private: a whole file mapped read-only into memory, for reading large weight files in place
// (the tensor views of tensor_view.h point into it). Not part of the public API.
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>

namespace robustcap::io::detail {

class MappedFile {
 public:
  // Maps the whole file (MAP_PRIVATE, PROT_READ; an empty file maps to no bytes). Throws kIo naming
  // the path when it cannot be opened, stat'ed or mapped.
  explicit MappedFile(const std::filesystem::path& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  std::span<const std::uint8_t> bytes() const noexcept { return {data_, size_}; }
  const std::string& name() const noexcept { return name_; }
  // Whether `range` lies inside the mapping.
  bool contains(std::span<const std::uint8_t> range) const noexcept;
  // The caller is done with `range` (inside the mapping): the pages wholly inside it leave this
  // process's resident set (madvise MADV_DONTNEED). The mapping is read-only and private, so the
  // bytes stay valid: touching them again reads them from the file (the page cache) again.
  void release(std::span<const std::uint8_t> range) const noexcept;

 private:
  std::string name_;
  const std::uint8_t* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace robustcap::io::detail
