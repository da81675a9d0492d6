// .npz archives through libzip: stored and deflate entries (zip64 as libzip handles it).
#include <zip.h>

#include <algorithm>
#include <memory>

#include "io/byte_io.h"
#include "io/zip_reader.h"
#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"

namespace robustcap::io {
namespace {

constexpr std::string_view kNpySuffix = ".npy";

std::string expected_text(std::initializer_list<std::int64_t> expected) {
  std::string s = "[";
  bool first = true;
  for (auto d : expected) {
    if (!first) s += ",";
    s += d < 0 ? std::string("*") : std::to_string(d);
    first = false;
  }
  return s + "]";
}

std::string key_list(const std::vector<std::pair<std::string, NpyArray>>& entries) {
  if (entries.empty()) return "none";
  std::string s;
  for (const auto& [key, array] : entries) {
    if (!s.empty()) s += ", ";
    s += key;
  }
  return s;
}

}  // namespace

bool NpzFile::contains(std::string_view key) const noexcept { return find(key) != nullptr; }

const NpyArray* NpzFile::find(std::string_view key) const noexcept {
  for (const auto& [name, array] : entries_) {
    if (name == key) return &array;
  }
  return nullptr;
}

const NpyArray& NpzFile::at(std::string_view key) const {
  if (const NpyArray* a = find(key)) return *a;
  throw Error(ErrorKind::kMissing, source_ + ": no array '" + std::string(key) + "' (has: " + key_list(entries_) + ")");
}

void NpzFile::set(std::string key, NpyArray array) {
  for (auto& [name, existing] : entries_) {
    if (name == key) {
      existing = std::move(array);
      return;
    }
  }
  entries_.emplace_back(std::move(key), std::move(array));
}

const NpyArray& NpzFile::at_shape(std::string_view key, std::initializer_list<std::int64_t> expected) const {
  const NpyArray& a = at(key);
  bool ok = a.shape.size() == expected.size();
  if (ok) {
    std::size_t k = 0;
    for (auto d : expected) {
      if (d >= 0 && a.shape[k] != d) ok = false;
      ++k;
    }
  }
  if (!ok) {
    throw Error(ErrorKind::kShape, source_ + ": " + std::string(key) + " is " + a.shape_text() + ", expected " +
                                       expected_text(expected));
  }
  return a;
}

std::vector<float> NpzFile::f32(std::string_view key, std::initializer_list<std::int64_t> expected) const {
  return at_shape(key, expected).to_f32(source_ + ": " + std::string(key));
}

NpzFile parse_npz(std::span<const std::uint8_t> bytes, std::string_view name) {
  NpzFile npz{std::string(name)};
  detail::ZipReader zip(bytes, name);
  for (std::size_t i = 0; i < zip.entry_count(); ++i) {
    const std::string& entry = zip.entry_name(i);
    // np.savez names every entry "<key>.npy"; anything else (directories, stray files) is not an array.
    if (entry.size() <= kNpySuffix.size() || !entry.ends_with(kNpySuffix)) continue;
    const auto data = zip.read(i);
    std::string key = entry.substr(0, entry.size() - kNpySuffix.size());
    npz.set(key, parse_npy(data, std::string(name) + ": " + entry));
  }
  return npz;
}

NpzFile read_npz(const std::filesystem::path& path) {
  const auto bytes = detail::read_file_bytes(path);
  return parse_npz(bytes, path.string());
}

void write_npz(const std::filesystem::path& path, const NpzFile& npz, bool compress) {
  const std::string where = path.string();
  if (npz.entries().empty()) {
    // libzip removes an archive with no entries on close; np.savez() writes a valid empty zip, i.e.
    // only the 22-byte end-of-central-directory record.
    const std::uint8_t empty_zip[22] = {'P', 'K', 5, 6};
    detail::write_file_bytes(path, empty_zip);
    return;
  }
  // Serialise first: libzip reads the buffers only in zip_close, so they must outlive it.
  std::vector<std::vector<std::uint8_t>> buffers;
  buffers.reserve(npz.entries().size());
  for (const auto& [key, array] : npz.entries()) buffers.push_back(serialize_npy(array));

  int error_code = 0;
  zip_t* archive = zip_open(where.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &error_code);
  if (archive == nullptr) {
    zip_error_t error;
    zip_error_init_with_code(&error, error_code);
    const std::string message = zip_error_strerror(&error);
    zip_error_fini(&error);
    throw Error(ErrorKind::kIo, where + ": cannot create archive (" + message + ")");
  }
  auto abandon = [&](const std::string& what) {
    const std::string message = zip_strerror(archive);
    zip_discard(archive);
    throw Error(ErrorKind::kIo, where + ": " + what + " (" + message + ")");
  };
  for (std::size_t i = 0; i < buffers.size(); ++i) {
    const std::string entry = npz.entries()[i].first + std::string(kNpySuffix);
    zip_source_t* source = zip_source_buffer(archive, buffers[i].data(), buffers[i].size(), 0);
    if (source == nullptr) abandon("cannot add entry " + entry);
    const zip_int64_t index = zip_file_add(archive, entry.c_str(), source, ZIP_FL_ENC_UTF_8 | ZIP_FL_OVERWRITE);
    if (index < 0) {
      zip_source_free(source);
      abandon("cannot add entry " + entry);
    }
    // A fixed timestamp: the same arrays give the same bytes (reproducible synthesis, diffable files).
    constexpr time_t kEntryTime = 946684800;  // 2000-01-01
    if (zip_file_set_mtime(archive, static_cast<zip_uint64_t>(index), kEntryTime, 0) != 0) {
      abandon("cannot set the time of " + entry);
    }
    const zip_int32_t method = compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE;
    if (zip_set_file_compression(archive, static_cast<zip_uint64_t>(index), method, 0) != 0) {
      abandon("cannot set compression of " + entry);
    }
  }
  if (zip_close(archive) != 0) abandon("cannot write archive");
}

}  // namespace robustcap::io
