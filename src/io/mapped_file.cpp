#include "io/mapped_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "robustcap/base/error.h"

namespace robustcap::io::detail {

MappedFile::MappedFile(const std::filesystem::path& path) : name_(path.string()) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(ErrorKind::kIo, name_ + ": cannot open for reading (" + std::strerror(errno) + ")");
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    throw Error(ErrorKind::kIo, name_ + ": cannot determine the file size (" + std::strerror(e) + ")");
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(ErrorKind::kIo, name_ + ": cannot open for reading (not a regular file)");
  }
  size_ = static_cast<std::size_t>(st.st_size);
  if (size_ > 0) {
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) {
      const int e = errno;
      ::close(fd);
      throw Error(ErrorKind::kIo, name_ + ": cannot map " + std::to_string(size_) + " bytes (" + std::strerror(e) + ")");
    }
    data_ = static_cast<const std::uint8_t*>(p);
    // Weight files are read front to back, once: ask for readahead of the whole file now (a no-op
    // when it is in the page cache already).
    ::madvise(p, size_, MADV_WILLNEED);
  }
  ::close(fd);  // the mapping keeps the file
}

MappedFile::~MappedFile() {
  if (data_ != nullptr) ::munmap(const_cast<std::uint8_t*>(data_), size_);
}

bool MappedFile::contains(std::span<const std::uint8_t> range) const noexcept {
  return data_ != nullptr && range.data() >= data_ && range.data() + range.size() <= data_ + size_;
}

void MappedFile::release(std::span<const std::uint8_t> range) const noexcept {
  if (!contains(range)) return;
  const auto page = static_cast<std::uintptr_t>(::sysconf(_SC_PAGESIZE));
  const auto begin = (reinterpret_cast<std::uintptr_t>(range.data()) + page - 1) / page * page;
  const auto end = (reinterpret_cast<std::uintptr_t>(range.data() + range.size())) / page * page;
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

}  // namespace robustcap::io::detail
