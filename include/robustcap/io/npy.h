#pragma once
// NumPy .npy arrays and .npz archives (stored and deflate entries, through libzip).
//
// Supported dtypes: <f4 <f8 <i4 <i8 |u1 |b1 (and |i1 <i2 <u2 <u4 <u8), <U (UTF-32 code points) and |S (bytes) strings; 0-d
// arrays; C order (Fortran-order files are transposed to C order on read). Every error names the
// file and the entry: "poses.npz: trans is [10,2], expected [T,3]".
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace robustcap::io {

// kI1..kU8: the other integer widths (SMPL conversions often store faces as <u4).
enum class DType : std::uint8_t { kF4, kF8, kI4, kI8, kU1, kB1, kUnicode, kBytes, kI1, kI2, kU2, kU4, kU8 };
std::string_view to_string(DType dtype) noexcept;  // numpy descr, e.g. "<f4", "<U7"-style without width

// One array: raw little-endian, C-order bytes plus dtype and shape.
struct NpyArray {
  DType dtype = DType::kF4;
  std::vector<std::int64_t> shape;  // empty = 0-d
  std::size_t item_size = 4;        // bytes per element (for <U: 4 * chars, |S: chars)
  std::vector<std::uint8_t> data;

  std::size_t size() const noexcept;  // number of elements (1 for 0-d)
  std::string shape_text() const;     // "[24,6890]"
  std::string descr() const;          // "<f4", "<U5", "|S3" ...
  bool is_numeric() const noexcept;

  // Element-wise conversion of any numeric dtype (bool as 0/1). Throws kDtype for strings.
  std::vector<float> to_f32(std::string_view what = {}) const;
  std::vector<double> to_f64(std::string_view what = {}) const;
  std::vector<std::int64_t> to_i64(std::string_view what = {}) const;
  // Scalar value of a 0-d or one-element numeric array.
  double scalar(std::string_view what = {}) const;
  // Strings of a <U or |S array (UTF-8); a 0-d string array gives one element.
  std::vector<std::string> to_strings(std::string_view what = {}) const;

  static NpyArray from_f32(std::vector<std::int64_t> shape, std::span<const float> values);
  static NpyArray from_f64(std::vector<std::int64_t> shape, std::span<const double> values);
  static NpyArray from_i32(std::vector<std::int64_t> shape, std::span<const std::int32_t> values);
  static NpyArray from_i64(std::vector<std::int64_t> shape, std::span<const std::int64_t> values);
  static NpyArray from_bool(std::vector<std::int64_t> shape, std::span<const bool> values);
  static NpyArray from_u8(std::vector<std::int64_t> shape, std::span<const std::uint8_t> values);
  static NpyArray scalar_f64(double value);
  static NpyArray scalar_bool(bool value);
  // A 0-d <U string (as np.array('male') writes it).
  static NpyArray from_string(std::string_view utf8);
  static NpyArray from_strings(std::vector<std::int64_t> shape, std::span<const std::string> utf8);
};

// Parse / serialise one .npy; `name` names the source in errors.
NpyArray parse_npy(std::span<const std::uint8_t> bytes, std::string_view name);
std::vector<std::uint8_t> serialize_npy(const NpyArray& array);
NpyArray read_npy(const std::filesystem::path& path);
void write_npy(const std::filesystem::path& path, const NpyArray& array);

// An .npz archive in file order; keys without the ".npy" suffix.
class NpzFile {
 public:
  NpzFile() = default;
  explicit NpzFile(std::string source_name) : source_(std::move(source_name)) {}

  const std::string& source() const noexcept { return source_; }
  bool contains(std::string_view key) const noexcept;
  // Throws kMissing: "<source>: no array 'key' (has: a, b, c)".
  const NpyArray& at(std::string_view key) const;
  const NpyArray* find(std::string_view key) const noexcept;
  // Adds or replaces.
  void set(std::string key, NpyArray array);
  const std::vector<std::pair<std::string, NpyArray>>& entries() const noexcept { return entries_; }

  // Checked access: `expected` holds dimensions, -1 for "any". Throws kShape:
  // "<source>: J_regressor is [24,100], expected [24,6890]".
  const NpyArray& at_shape(std::string_view key, std::initializer_list<std::int64_t> expected) const;
  // Floats of an array whose shape matches `expected` (see at_shape).
  std::vector<float> f32(std::string_view key, std::initializer_list<std::int64_t> expected) const;

 private:
  std::string source_;
  std::vector<std::pair<std::string, NpyArray>> entries_;
};

NpzFile read_npz(const std::filesystem::path& path);
NpzFile parse_npz(std::span<const std::uint8_t> bytes, std::string_view name);
// compress = deflate entries (np.savez_compressed); otherwise stored (np.savez).
void write_npz(const std::filesystem::path& path, const NpzFile& npz, bool compress = true);

}  // namespace robustcap::io
