#include "io/zip_reader.h"

#include <zip.h>

#include "robustcap/base/error.h"

namespace robustcap::io::detail {
namespace {

// Deflate cannot expand data by more than about 1032:1; a larger claimed size is a corrupt header,
// and trusting it would make us allocate whatever a broken file asks for.
constexpr std::uint64_t kMaxDeflateRatio = 1032;

}  // namespace

ZipReader::ZipReader(std::span<const std::uint8_t> bytes, std::string_view name)
    : name_(name), archive_size_(bytes.size()) {
  // The smallest zip is its 22-byte end-of-central-directory record (what np.savez writes for no
  // arrays); libzip would read a shorter buffer, an empty file included, as an archive with no entries.
  constexpr std::size_t kEndOfCentralDirectoryBytes = 22;
  if (bytes.size() < kEndOfCentralDirectoryBytes)
    throw Error(ErrorKind::kFormat, name_ + ": expected a zip archive of at least 22 bytes, got " +
                                        std::to_string(bytes.size()) + (bytes.empty() ? " (an empty file)" : " (truncated)"));
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* source = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &error);
  if (source == nullptr) {
    const std::string message = zip_error_strerror(&error);
    zip_error_fini(&error);
    throw Error(ErrorKind::kIo, name_ + ": cannot open the zip archive (" + message + ")");
  }
  archive_ = zip_open_from_source(source, ZIP_RDONLY | ZIP_CHECKCONS, &error);
  if (archive_ == nullptr) {
    zip_source_free(source);
    const std::string message = zip_error_strerror(&error);
    zip_error_fini(&error);
    throw Error(ErrorKind::kFormat, name_ + ": corrupt or truncated zip archive (" + message + ")");
  }
  zip_error_fini(&error);
  const zip_int64_t count = zip_get_num_entries(archive_, 0);
  names_.reserve(static_cast<std::size_t>(count > 0 ? count : 0));
  for (zip_int64_t i = 0; i < count; ++i) {
    const char* entry = zip_get_name(archive_, static_cast<zip_uint64_t>(i), ZIP_FL_ENC_GUESS);
    if (entry == nullptr) {
      const std::string message = zip_strerror(archive_);
      zip_discard(archive_);
      throw Error(ErrorKind::kFormat, name_ + ": corrupt zip directory at entry " + std::to_string(i) + " (" +
                                          message + ")");
    }
    names_.emplace_back(entry);
  }
}

ZipReader::~ZipReader() {
  if (archive_ != nullptr) zip_discard(archive_);
}

std::int64_t ZipReader::find(std::string_view entry) const noexcept {
  for (std::size_t i = 0; i < names_.size(); ++i) {
    if (names_[i] == entry) return static_cast<std::int64_t>(i);
  }
  return -1;
}

std::vector<std::uint8_t> ZipReader::read(std::size_t index) const {
  const std::string& entry = names_.at(index);
  zip_stat_t st;
  zip_stat_init(&st);
  if (zip_stat_index(archive_, index, 0, &st) != 0) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": cannot stat entry (" + zip_strerror(archive_) + ")");
  }
  if ((st.valid & ZIP_STAT_SIZE) == 0 || (st.valid & ZIP_STAT_COMP_SIZE) == 0 || st.comp_size > archive_size_ ||
      st.size > st.comp_size * kMaxDeflateRatio + 1024) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": corrupt zip entry sizes (" +
                                        std::to_string(st.comp_size) + " compressed, " + std::to_string(st.size) +
                                        " uncompressed, archive " + std::to_string(archive_size_) + " bytes)");
  }
  zip_file_t* file = zip_fopen_index(archive_, index, 0);
  if (file == nullptr) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": cannot open entry (" + zip_strerror(archive_) + ")");
  }
  std::vector<std::uint8_t> data(static_cast<std::size_t>(st.size));
  std::uint64_t done = 0;
  while (done < st.size) {
    const zip_int64_t n = zip_fread(file, data.data() + done, st.size - done);
    if (n < 0) {
      const std::string message = zip_error_strerror(zip_file_get_error(file));
      zip_fclose(file);
      throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": corrupt zip entry (" + message + ")");
    }
    if (n == 0) break;
    done += static_cast<std::uint64_t>(n);
  }
  // Reading to the end makes libzip verify the CRC; a short read means the entry is truncated.
  std::uint8_t extra = 0;
  const zip_int64_t tail = zip_fread(file, &extra, 1);
  const std::string tail_message = tail < 0 ? zip_error_strerror(zip_file_get_error(file)) : "";
  zip_fclose(file);
  if (done != st.size) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": corrupt zip entry (read " + std::to_string(done) +
                                        " of " + std::to_string(st.size) + " bytes)");
  }
  if (tail != 0) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": corrupt zip entry (" +
                                        (tail < 0 ? tail_message : std::string("longer than its stated size")) + ")");
  }
  return data;
}

}  // namespace robustcap::io::detail
