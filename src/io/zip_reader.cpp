#include "io/zip_reader.h"

#include <zip.h>
#include <zlib.h>

#include <limits>

#include <algorithm>
#include <cstdio>

#include "robustcap/base/error.h"

namespace robustcap::io::detail {
namespace {

// Deflate cannot expand data by more than about 1032:1; a larger claimed size is a corrupt header,
// and trusting it would make us allocate whatever a broken file asks for.
constexpr std::uint64_t kMaxDeflateRatio = 1032;
constexpr std::uint64_t kUnknown = std::numeric_limits<std::uint64_t>::max();

std::uint64_t le(std::span<const std::uint8_t> b, std::uint64_t at, int bytes) {
  std::uint64_t v = 0;
  for (int i = bytes; i-- > 0;) v = v << 8 | b[static_cast<std::size_t>(at) + static_cast<std::size_t>(i)];
  return v;
}

}  // namespace

ZipReader::ZipReader(std::span<const std::uint8_t> bytes, std::string_view name)
    : name_(name), bytes_(bytes), archive_size_(bytes.size()) {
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

void ZipReader::locate_local_headers() const {
  located_ = true;
  local_header_.assign(names_.size(), kUnknown);
  const auto b = bytes_;
  const std::uint64_t size = b.size();
  // The end-of-central-directory record: the last signature within its 22 + 65535 comment bytes.
  constexpr std::uint64_t kEocd = 22;
  if (size < kEocd) return;
  std::uint64_t eocd = kUnknown;
  const std::uint64_t lowest = size > kEocd + 65535 ? size - kEocd - 65535 : 0;
  for (std::uint64_t at = size - kEocd + 1; at-- > lowest;) {
    if (le(b, at, 4) == 0x06054b50) {
      eocd = at;
      break;
    }
  }
  if (eocd == kUnknown) return;
  std::uint64_t entries = le(b, eocd + 10, 2);
  std::uint64_t cd_offset = le(b, eocd + 16, 4);
  if (entries == 0xffff || cd_offset == 0xffffffff) {
    // zip64: the locator just before the record points at the zip64 end of central directory.
    if (eocd < 20 || le(b, eocd - 20, 4) != 0x07064b50) return;
    const std::uint64_t eocd64 = le(b, eocd - 20 + 8, 8);
    if (size < 56 || eocd64 > size - 56 || le(b, eocd64, 4) != 0x06064b50) return;
    entries = le(b, eocd64 + 32, 8);
    cd_offset = le(b, eocd64 + 48, 8);
  }
  std::uint64_t at = cd_offset;
  for (std::uint64_t i = 0; i < entries && i < names_.size(); ++i) {
    if (at > size || size - at < 46 || le(b, at, 4) != 0x02014b50) return;
    const std::uint64_t name_len = le(b, at + 28, 2), extra_len = le(b, at + 30, 2), comment_len = le(b, at + 32, 2);
    if (size - at - 46 < name_len + extra_len + comment_len) return;
    const std::string_view entry(reinterpret_cast<const char*>(b.data() + at + 46), static_cast<std::size_t>(name_len));
    std::uint64_t offset = le(b, at + 42, 4);
    if (offset == 0xffffffff) {
      // The zip64 extra field holds, in order, the sizes that overflowed and then the offset.
      offset = kUnknown;
      std::uint64_t x = at + 46 + name_len;
      const std::uint64_t x_end = x + extra_len;
      while (x + 4 <= x_end) {
        const std::uint64_t id = le(b, x, 2), len = le(b, x + 2, 2);
        if (x + 4 + len > x_end) break;
        if (id == 0x0001) {
          std::uint64_t field = x + 4;
          if (le(b, at + 24, 4) == 0xffffffff) field += 8;
          if (le(b, at + 20, 4) == 0xffffffff) field += 8;
          if (field + 8 <= x + 4 + len) offset = le(b, field, 8);
          break;
        }
        x += 4 + len;
      }
    }
    // libzip numbers the entries in central-directory order; the name confirms the match.
    if (entry == names_[static_cast<std::size_t>(i)]) local_header_[static_cast<std::size_t>(i)] = offset;
    at += 46 + name_len + extra_len + comment_len;
  }
}

std::optional<std::span<const std::uint8_t>> ZipReader::stored_bytes(std::size_t index) const {
  const std::string& entry = names_.at(index);
  zip_stat_t st;
  zip_stat_init(&st);
  if (zip_stat_index(archive_, index, 0, &st) != 0) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": cannot stat entry (" + zip_strerror(archive_) + ")");
  }
  constexpr auto kNeeded = ZIP_STAT_SIZE | ZIP_STAT_COMP_SIZE | ZIP_STAT_COMP_METHOD | ZIP_STAT_CRC;
  if ((st.valid & kNeeded) != kNeeded || st.comp_method != ZIP_CM_STORE || st.comp_size != st.size) return std::nullopt;
  // An encrypted entry's stored bytes are not its data: read() it (libzip says what is wrong).
  if ((st.valid & ZIP_STAT_ENCRYPTION_METHOD) == 0 || st.encryption_method != ZIP_EM_NONE) return std::nullopt;
  if (!located_) locate_local_headers();
  const std::uint64_t header = local_header_[index];
  const std::uint64_t size = bytes_.size();
  if (header == kUnknown || header > size || size - header < 30 || le(bytes_, header, 4) != 0x04034b50) return std::nullopt;
  const std::uint64_t begin = header + 30 + le(bytes_, header + 26, 2) + le(bytes_, header + 28, 2);
  if (begin > size || size - begin < st.size) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": stored entry of " + std::to_string(st.size) +
                                        " bytes runs past the end of the archive (" + std::to_string(size) + " bytes)");
  }
  return bytes_.subspan(static_cast<std::size_t>(begin), static_cast<std::size_t>(st.size));
}

void ZipReader::check_crc(std::size_t index, std::span<const std::uint8_t> bytes) const {
  const std::string& entry = names_.at(index);
  zip_stat_t st;
  zip_stat_init(&st);
  if (zip_stat_index(archive_, index, 0, &st) != 0 || (st.valid & ZIP_STAT_CRC) == 0) {
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": entry has no CRC-32 to check");
  }
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths: feed large entries in pieces.
  constexpr std::size_t kPiece = std::size_t{1} << 30;
  for (std::size_t done = 0; done < bytes.size(); done += kPiece) {
    const std::size_t n = std::min(kPiece, bytes.size() - done);
    crc = crc32(crc, bytes.data() + done, static_cast<uInt>(n));
  }
  if (crc != st.crc) {
    char found[16], expected[16];
    std::snprintf(found, sizeof found, "%08lx", static_cast<unsigned long>(crc));
    std::snprintf(expected, sizeof expected, "%08lx", static_cast<unsigned long>(st.crc));
    throw Error(ErrorKind::kFormat, name_ + ": " + entry + ": corrupt zip entry (CRC-32 " + found + ", expected " +
                                        expected + ")");
  }
}

}  // namespace robustcap::io::detail
