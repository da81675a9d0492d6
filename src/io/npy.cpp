// .npy reading and writing (format versions 1.0, 2.0 and 3.0).
//
// The header is a Python dict literal: {'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }.
// We parse exactly the subset NumPy writes (string, bool and int-tuple values) rather than a general
// Python literal, so anything unexpected is reported instead of being guessed at.
#include "robustcap/io/npy.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <optional>

#include "io/byte_io.h"
#include "robustcap/base/error.h"

namespace robustcap::io {
namespace {

constexpr std::uint8_t kMagic[] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
constexpr std::size_t kMagicSize = sizeof(kMagic);
// NumPy pads the header so the data starts on a 64-byte boundary (aligned loads, memory maps).
constexpr std::size_t kHeaderAlignment = 64;

[[noreturn]] void fail(ErrorKind kind, std::string_view name, const std::string& message) {
  throw Error(kind, std::string(name) + ": " + message);
}

std::string label(std::string_view what) { return what.empty() ? std::string("array") : std::string(what); }

// --- header dict parsing -------------------------------------------------------------------

struct HeaderValue {
  enum class Kind { kString, kBool, kTuple } kind = Kind::kString;
  std::string text;
  bool flag = false;
  std::vector<std::int64_t> ints;
};

class HeaderParser {
 public:
  HeaderParser(std::string_view text, std::string_view name) : text_(text), name_(name) {}

  std::vector<std::pair<std::string, HeaderValue>> parse_dict() {
    std::vector<std::pair<std::string, HeaderValue>> items;
    skip_space();
    expect('{');
    while (true) {
      skip_space();
      if (peek() == '}') { ++pos_; break; }
      std::string key = parse_string();
      skip_space();
      expect(':');
      skip_space();
      HeaderValue value = parse_value(key);
      items.emplace_back(std::move(key), std::move(value));
      skip_space();
      if (peek() == ',') { ++pos_; continue; }
      if (peek() == '}') { ++pos_; break; }
      error("expected ',' or '}'");
    }
    skip_space();
    if (pos_ != text_.size()) error("unexpected text after the dict");
    return items;
  }

 private:
  [[noreturn]] void error(const std::string& why) const {
    std::string shown(text_.substr(0, 120));
    fail(ErrorKind::kFormat, name_, "bad header dict (" + why + " at column " + std::to_string(pos_) +
                                        "): " + shown);
  }
  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  void skip_space() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  void expect(char c) {
    if (peek() != c) error(std::string("expected '") + c + "'");
    ++pos_;
  }
  std::string parse_string() {
    const char quote = peek();
    if (quote != '\'' && quote != '"') error("expected a quoted string");
    ++pos_;
    const std::size_t end = text_.find(quote, pos_);
    if (end == std::string_view::npos) error("unterminated string");
    std::string s(text_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return s;
  }
  std::int64_t parse_int() {
    const std::size_t start = pos_;
    std::int64_t value = 0;
    while (std::isdigit(static_cast<unsigned char>(peek()))) {
      if (__builtin_mul_overflow(value, 10, &value) || __builtin_add_overflow(value, peek() - '0', &value)) {
        error("dimension too large");
      }
      ++pos_;
    }
    if (pos_ == start) error("expected a non-negative integer");
    // NumPy on some platforms wrote "3L" for Python 2 longs.
    if (peek() == 'L') ++pos_;
    return value;
  }
  HeaderValue parse_value(const std::string& key) {
    HeaderValue v;
    const char c = peek();
    if (c == '\'' || c == '"') {
      v.kind = HeaderValue::Kind::kString;
      v.text = parse_string();
    } else if (text_.substr(pos_, 4) == "True") {
      v.kind = HeaderValue::Kind::kBool;
      v.flag = true;
      pos_ += 4;
    } else if (text_.substr(pos_, 5) == "False") {
      v.kind = HeaderValue::Kind::kBool;
      v.flag = false;
      pos_ += 5;
    } else if (c == '(') {
      v.kind = HeaderValue::Kind::kTuple;
      ++pos_;
      while (true) {
        skip_space();
        if (peek() == ')') { ++pos_; break; }
        v.ints.push_back(parse_int());
        skip_space();
        if (peek() == ',') { ++pos_; continue; }
        if (peek() == ')') { ++pos_; break; }
        error("expected ',' or ')' in the shape");
      }
    } else if (c == '[' && key == "descr") {
      // A list descr is a structured dtype (record array).
      fail(ErrorKind::kDtype, name_, "unsupported dtype: structured arrays are not supported");
    } else {
      error("unexpected value");
    }
    return v;
  }

  std::string_view text_;
  std::string_view name_;
  std::size_t pos_ = 0;
};

struct ParsedDescr {
  DType dtype;
  std::size_t item_size;
};

constexpr std::string_view kSupportedDtypes = "<f4, <f8, <i4, <i8, |u1, |b1, <U<n>, |S<n>";

ParsedDescr parse_descr(const std::string& descr, std::string_view name) {
  auto unsupported = [&]() -> ParsedDescr {
    fail(ErrorKind::kDtype, name, "unsupported dtype '" + descr + "' (expected one of " +
                                      std::string(kSupportedDtypes) + ")");
  };
  if (descr.size() < 2) return unsupported();
  const char order = descr[0];
  if (order != '<' && order != '>' && order != '=' && order != '|') return unsupported();
  const char kind = descr[1];
  const std::string width_text = descr.substr(2);
  if (width_text.empty() && kind != 'U' && kind != 'S') return unsupported();
  std::uint64_t width = 0;
  for (char c : width_text) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return unsupported();
    width = width * 10 + static_cast<std::uint64_t>(c - '0');
    if (width > (std::uint64_t{1} << 32)) return unsupported();
  }
  // Elements wider than one byte have a byte order; '>' means big-endian, which we do not convert.
  const bool multi_byte = (kind == 'U') || ((kind == 'f' || kind == 'i' || kind == 'u') && width > 1);
  if (order == '>' && multi_byte) {
    fail(ErrorKind::kDtype, name, "big-endian dtype '" + descr +
                                      "' is not supported (expected little-endian '<'); "
                                      "convert with arr.astype(arr.dtype.newbyteorder('<'))");
  }
  switch (kind) {
    case 'f':
      if (width == 4) return {DType::kF4, 4};
      if (width == 8) return {DType::kF8, 8};
      break;
    case 'i':
      if (width == 1) return {DType::kI1, 1};
      if (width == 2) return {DType::kI2, 2};
      if (width == 4) return {DType::kI4, 4};
      if (width == 8) return {DType::kI8, 8};
      break;
    case 'u':
      if (width == 1) return {DType::kU1, 1};
      if (width == 2) return {DType::kU2, 2};
      if (width == 4) return {DType::kU4, 4};
      if (width == 8) return {DType::kU8, 8};
      break;
    case 'b':
      if (width == 1) return {DType::kB1, 1};
      break;
    case 'U': return {DType::kUnicode, static_cast<std::size_t>(width) * 4};
    case 'S': return {DType::kBytes, static_cast<std::size_t>(width)};
    default: break;
  }
  return unsupported();
}

// Fortran-order (column-major) bytes to C order. dst[C index] = src[F index] for every element.
std::vector<std::uint8_t> fortran_to_c(std::span<const std::uint8_t> src, const std::vector<std::int64_t>& shape,
                                       std::size_t item_size, std::size_t count) {
  std::vector<std::uint8_t> dst(src.size());
  const std::size_t rank = shape.size();
  std::vector<std::uint64_t> f_stride(rank, 1);
  for (std::size_t k = 1; k < rank; ++k) f_stride[k] = f_stride[k - 1] * static_cast<std::uint64_t>(shape[k - 1]);
  std::vector<std::int64_t> index(rank, 0);
  for (std::size_t c = 0; c < count; ++c) {
    std::uint64_t f = 0;
    for (std::size_t k = 0; k < rank; ++k) f += static_cast<std::uint64_t>(index[k]) * f_stride[k];
    std::memcpy(dst.data() + c * item_size, src.data() + f * item_size, item_size);
    // Advance the C-order multi-index (last axis fastest).
    for (std::size_t k = rank; k-- > 0;) {
      if (++index[k] < shape[k]) break;
      index[k] = 0;
    }
  }
  return dst;
}

template <typename T, typename Out>
void convert_numeric(const NpyArray& a, std::vector<Out>& out) {
  const std::size_t n = a.size();
  out.resize(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<Out>(detail::load_le<T>(a.data.data() + i * sizeof(T)));
}

template <typename Out>
std::vector<Out> convert(const NpyArray& a, std::string_view what) {
  std::vector<Out> out;
  switch (a.dtype) {
    case DType::kF4: convert_numeric<float>(a, out); break;
    case DType::kF8: convert_numeric<double>(a, out); break;
    case DType::kI4: convert_numeric<std::int32_t>(a, out); break;
    case DType::kI8: convert_numeric<std::int64_t>(a, out); break;
    case DType::kU1: convert_numeric<std::uint8_t>(a, out); break;
    case DType::kI1: convert_numeric<std::int8_t>(a, out); break;
    case DType::kI2: convert_numeric<std::int16_t>(a, out); break;
    case DType::kU2: convert_numeric<std::uint16_t>(a, out); break;
    case DType::kU4: convert_numeric<std::uint32_t>(a, out); break;
    case DType::kU8: convert_numeric<std::uint64_t>(a, out); break;
    case DType::kB1: {
      out.resize(a.size());
      for (std::size_t i = 0; i < a.size(); ++i) out[i] = a.data[i] != 0 ? Out{1} : Out{0};
      break;
    }
    case DType::kUnicode:
    case DType::kBytes:
      throw Error(ErrorKind::kDtype, label(what) + ": expected a numeric array, got " + a.descr());
  }
  return out;
}

template <typename T>
NpyArray make_numeric(DType dtype, std::vector<std::int64_t> shape, std::span<const T> values) {
  NpyArray a;
  a.dtype = dtype;
  a.shape = std::move(shape);
  a.item_size = sizeof(T);
  if (a.size() != values.size()) {
    throw Error(ErrorKind::kShape, "NpyArray: shape " + shape_string(a.shape) + " needs " +
                                       std::to_string(a.size()) + " values, got " + std::to_string(values.size()));
  }
  a.data.resize(values.size() * sizeof(T));
  if (!values.empty()) std::memcpy(a.data.data(), values.data(), a.data.size());
  return a;
}

}  // namespace

std::string_view to_string(DType dtype) noexcept {
  switch (dtype) {
    case DType::kF4: return "<f4";
    case DType::kF8: return "<f8";
    case DType::kI4: return "<i4";
    case DType::kI8: return "<i8";
    case DType::kU1: return "|u1";
    case DType::kB1: return "|b1";
    case DType::kI1: return "|i1";
    case DType::kI2: return "<i2";
    case DType::kU2: return "<u2";
    case DType::kU4: return "<u4";
    case DType::kU8: return "<u8";
    case DType::kUnicode: return "<U";
    case DType::kBytes: return "|S";
  }
  return "?";
}

std::size_t NpyArray::size() const noexcept {
  std::size_t n = 1;
  for (auto d : shape) n *= static_cast<std::size_t>(d);
  return n;
}

std::string NpyArray::shape_text() const { return shape_string(shape); }

std::string NpyArray::descr() const {
  if (dtype == DType::kUnicode) return "<U" + std::to_string(item_size / 4);
  if (dtype == DType::kBytes) return "|S" + std::to_string(item_size);
  return std::string(to_string(dtype));
}

bool NpyArray::is_numeric() const noexcept { return dtype != DType::kUnicode && dtype != DType::kBytes; }

std::vector<float> NpyArray::to_f32(std::string_view what) const { return convert<float>(*this, what); }
std::vector<double> NpyArray::to_f64(std::string_view what) const { return convert<double>(*this, what); }
std::vector<std::int64_t> NpyArray::to_i64(std::string_view what) const {
  if (dtype == DType::kF4 || dtype == DType::kF8) {
    // Truncating floats to integers silently would hide a wrong file; demand an integer dtype.
    throw Error(ErrorKind::kDtype, label(what) + ": expected an integer or bool array, got " + descr());
  }
  return convert<std::int64_t>(*this, what);
}

double NpyArray::scalar(std::string_view what) const {
  if (size() != 1) {
    throw Error(ErrorKind::kShape, label(what) + ": expected a scalar (one element), got shape " + shape_text());
  }
  return to_f64(what).front();
}

std::vector<std::string> NpyArray::to_strings(std::string_view what) const {
  if (dtype != DType::kUnicode && dtype != DType::kBytes) {
    throw Error(ErrorKind::kDtype, label(what) + ": expected a string array (<U or |S), got " + descr());
  }
  const std::size_t n = size();
  std::vector<std::string> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* p = data.data() + i * item_size;
    if (dtype == DType::kBytes) {
      // NumPy strips trailing NULs from fixed-width byte strings.
      std::size_t len = item_size;
      while (len > 0 && p[len - 1] == 0) --len;
      out.emplace_back(reinterpret_cast<const char*>(p), len);
    } else {
      std::u32string cps(item_size / 4, U'\0');
      for (std::size_t k = 0; k < cps.size(); ++k) cps[k] = detail::load_le<char32_t>(p + 4 * k);
      while (!cps.empty() && cps.back() == U'\0') cps.pop_back();
      out.push_back(detail::code_points_to_utf8(cps, label(what)));
    }
  }
  return out;
}

NpyArray NpyArray::from_f32(std::vector<std::int64_t> shape, std::span<const float> values) {
  return make_numeric(DType::kF4, std::move(shape), values);
}
NpyArray NpyArray::from_f64(std::vector<std::int64_t> shape, std::span<const double> values) {
  return make_numeric(DType::kF8, std::move(shape), values);
}
NpyArray NpyArray::from_i32(std::vector<std::int64_t> shape, std::span<const std::int32_t> values) {
  return make_numeric(DType::kI4, std::move(shape), values);
}
NpyArray NpyArray::from_i64(std::vector<std::int64_t> shape, std::span<const std::int64_t> values) {
  return make_numeric(DType::kI8, std::move(shape), values);
}
NpyArray NpyArray::from_u8(std::vector<std::int64_t> shape, std::span<const std::uint8_t> values) {
  return make_numeric(DType::kU1, std::move(shape), values);
}
NpyArray NpyArray::from_bool(std::vector<std::int64_t> shape, std::span<const bool> values) {
  std::vector<std::uint8_t> bytes(values.size());
  for (std::size_t i = 0; i < values.size(); ++i) bytes[i] = values[i] ? 1 : 0;
  NpyArray a = make_numeric<std::uint8_t>(DType::kB1, std::move(shape), bytes);
  return a;
}
NpyArray NpyArray::scalar_f64(double value) { return from_f64({}, std::span<const double>(&value, 1)); }
NpyArray NpyArray::scalar_bool(bool value) {
  const bool values[] = {value};
  return from_bool({}, values);
}
NpyArray NpyArray::from_string(std::string_view utf8) {
  const std::string values[] = {std::string(utf8)};
  return from_strings({}, values);
}
NpyArray NpyArray::from_strings(std::vector<std::int64_t> shape, std::span<const std::string> utf8) {
  NpyArray a;
  a.dtype = DType::kUnicode;
  a.shape = std::move(shape);
  if (a.size() != utf8.size()) {
    throw Error(ErrorKind::kShape, "NpyArray: shape " + shape_string(a.shape) + " needs " +
                                       std::to_string(a.size()) + " strings, got " + std::to_string(utf8.size()));
  }
  std::vector<std::u32string> cps;
  cps.reserve(utf8.size());
  std::size_t width = 1;  // NumPy never writes <U0 for string data: np.array('') is <U1.
  for (const auto& s : utf8) {
    cps.push_back(detail::utf8_to_code_points(s, "NpyArray::from_strings"));
    width = std::max(width, cps.back().size());
  }
  a.item_size = 4 * width;
  a.data.assign(a.size() * a.item_size, 0);
  for (std::size_t i = 0; i < cps.size(); ++i) {
    for (std::size_t k = 0; k < cps[i].size(); ++k) {
      const char32_t cp = cps[i][k];
      std::memcpy(a.data.data() + i * a.item_size + 4 * k, &cp, 4);
    }
  }
  return a;
}

NpyArray parse_npy(std::span<const std::uint8_t> bytes, std::string_view name) {
  const std::size_t magic_seen = std::min(bytes.size(), kMagicSize);
  const bool magic_prefix_ok = std::equal(kMagic, kMagic + magic_seen, bytes.begin());
  if (bytes.size() < kMagicSize + 2 || !magic_prefix_ok) {
    if (magic_prefix_ok) {
      fail(ErrorKind::kFormat, name, "truncated: " + std::to_string(bytes.size()) +
                                         " bytes, expected at least the 10-byte .npy preamble");
    }
    fail(ErrorKind::kFormat, name, "bad magic: expected \\x93NUMPY, not a .npy array");
  }
  const std::uint8_t major = bytes[kMagicSize];
  const std::uint8_t minor = bytes[kMagicSize + 1];
  std::size_t header_len = 0;
  std::size_t header_start = 0;
  if (major == 1) {
    if (bytes.size() < 10) fail(ErrorKind::kFormat, name, "truncated in the header length");
    header_len = detail::load_le<std::uint16_t>(bytes.data() + 8);
    header_start = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) fail(ErrorKind::kFormat, name, "truncated in the header length");
    header_len = detail::load_le<std::uint32_t>(bytes.data() + 8);
    header_start = 12;
  } else {
    fail(ErrorKind::kUnsupported, name, "unsupported .npy version " + std::to_string(major) + "." +
                                            std::to_string(minor) + " (expected 1.0, 2.0 or 3.0)");
  }
  if (header_len > bytes.size() - header_start) {
    fail(ErrorKind::kFormat, name, "truncated: header is " + std::to_string(header_len) + " bytes, file has " +
                                       std::to_string(bytes.size() - header_start) + " after the preamble");
  }
  // Version 1/2 headers are latin-1 and version 3 UTF-8; the keys and values we accept are ASCII.
  const std::string_view header(reinterpret_cast<const char*>(bytes.data() + header_start), header_len);
  const auto items = HeaderParser(header, name).parse_dict();

  const HeaderValue* descr = nullptr;
  const HeaderValue* fortran = nullptr;
  const HeaderValue* shape = nullptr;
  for (const auto& [key, value] : items) {
    if (key == "descr") descr = &value;
    else if (key == "fortran_order") fortran = &value;
    else if (key == "shape") shape = &value;
    else fail(ErrorKind::kFormat, name, "bad header dict: unexpected key '" + key + "'");
  }
  if (descr == nullptr || fortran == nullptr || shape == nullptr) {
    fail(ErrorKind::kFormat, name, "bad header dict: expected keys descr, fortran_order and shape");
  }
  if (descr->kind != HeaderValue::Kind::kString) fail(ErrorKind::kFormat, name, "bad header dict: descr is not a string");
  if (fortran->kind != HeaderValue::Kind::kBool) {
    fail(ErrorKind::kFormat, name, "bad header dict: fortran_order is not True/False");
  }
  if (shape->kind != HeaderValue::Kind::kTuple) fail(ErrorKind::kFormat, name, "bad header dict: shape is not a tuple");

  const ParsedDescr parsed = parse_descr(descr->text, name);
  NpyArray a;
  a.dtype = parsed.dtype;
  a.item_size = parsed.item_size;
  a.shape = shape->ints;

  std::uint64_t count = 1;
  for (auto d : a.shape) {
    if (!detail::checked_mul(count, static_cast<std::uint64_t>(d), count)) {
      fail(ErrorKind::kFormat, name, "shape " + a.shape_text() + " overflows");
    }
  }
  std::uint64_t needed = 0;
  if (!detail::checked_mul(count, a.item_size, needed)) fail(ErrorKind::kFormat, name, "shape " + a.shape_text() + " overflows");
  const std::size_t data_start = header_start + header_len;
  const std::size_t available = bytes.size() - data_start;
  if (needed > available) {
    fail(ErrorKind::kFormat, name, "data is " + std::to_string(available) + " bytes, expected " +
                                       std::to_string(needed) + " for shape " + a.shape_text() + " of " +
                                       a.descr() + " (truncated?)");
  }
  const auto payload = bytes.subspan(data_start, static_cast<std::size_t>(needed));
  if (fortran->flag && a.shape.size() > 1) {
    a.data = fortran_to_c(payload, a.shape, a.item_size, static_cast<std::size_t>(count));
  } else {
    a.data.assign(payload.begin(), payload.end());
  }
  return a;
}

std::vector<std::uint8_t> serialize_npy(const NpyArray& array) {
  if (array.data.size() != array.size() * array.item_size) {
    throw Error(ErrorKind::kShape, "serialize_npy: " + array.descr() + " array of shape " + array.shape_text() +
                                       " needs " + std::to_string(array.size() * array.item_size) +
                                       " bytes, got " + std::to_string(array.data.size()));
  }
  std::string dict = "{'descr': '" + array.descr() + "', 'fortran_order': False, 'shape': (";
  for (std::size_t k = 0; k < array.shape.size(); ++k) {
    dict += std::to_string(array.shape[k]);
    if (k + 1 < array.shape.size() || array.shape.size() == 1) dict += ",";
    if (k + 1 < array.shape.size()) dict += " ";
  }
  dict += "), }";
  // Version 1.0 when the header fits its 16-bit length, else 2.0 (as numpy.lib.format does).
  std::uint8_t major = 1;
  std::size_t preamble = kMagicSize + 2 + 2;
  std::size_t total = preamble + dict.size() + 1;
  if (((total + kHeaderAlignment - 1) / kHeaderAlignment) * kHeaderAlignment - preamble > 0xffff) {
    major = 2;
    preamble = kMagicSize + 2 + 4;
    total = preamble + dict.size() + 1;
  }
  const std::size_t padded = ((total + kHeaderAlignment - 1) / kHeaderAlignment) * kHeaderAlignment;
  dict.append(padded - total, ' ');
  dict.push_back('\n');
  const std::size_t header_len = dict.size();

  // Filled by offset rather than by insert(): simpler to check against the layout above.
  const std::size_t length_bytes = major == 1 ? 2 : 4;
  std::vector<std::uint8_t> out(kMagicSize + 2 + length_bytes + header_len + array.data.size());
  std::memcpy(out.data(), kMagic, kMagicSize);
  out[kMagicSize] = major;
  out[kMagicSize + 1] = 0;
  if (major == 1) {
    const auto len16 = static_cast<std::uint16_t>(header_len);
    std::memcpy(out.data() + kMagicSize + 2, &len16, 2);
  } else {
    const auto len32 = static_cast<std::uint32_t>(header_len);
    std::memcpy(out.data() + kMagicSize + 2, &len32, 4);
  }
  std::uint8_t* cursor = out.data() + kMagicSize + 2 + length_bytes;
  std::memcpy(cursor, dict.data(), header_len);
  if (!array.data.empty()) std::memcpy(cursor + header_len, array.data.data(), array.data.size());
  return out;
}

NpyArray read_npy(const std::filesystem::path& path) {
  const auto bytes = detail::read_file_bytes(path);
  return parse_npy(bytes, path.string());
}

void write_npy(const std::filesystem::path& path, const NpyArray& array) {
  detail::write_file_bytes(path, serialize_npy(array));
}

}  // namespace robustcap::io
