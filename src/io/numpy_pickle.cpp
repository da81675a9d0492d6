// Python pickles of NumPy arrays (include/robustcap/io/numpy_pickle.h) on the private pickle VM.
//
// NumPy pickles an ndarray as `_reconstruct(ndarray, (0,), b'b')` followed by BUILD with the state
// (version, shape, dtype, is_fortran, raw bytes), and a dtype as `dtype('f8', False, True)` followed
// by BUILD with (version, byte order, ...). Protocol 5 writes `_frombuffer(buffer, dtype, shape,
// order)` instead. Python 3 at protocol 2 wraps the raw bytes as `_codecs.encode(text, 'latin1')`.
#include "robustcap/io/numpy_pickle.h"

#include <algorithm>
#include <cstring>
#include <optional>
#include <unordered_map>

#include "io/byte_io.h"
#include "io/pickle.h"
#include "robustcap/base/error.h"

namespace robustcap::io {

namespace {

using detail::PickleNode;
using detail::PickleRef;
using Kind = PickleNode::Kind;

struct DTypeInfo {
  DType dtype = DType::kF8;
  std::size_t item_size = 8;
  bool big_endian = false;
};

// An ndarray or a dtype being rebuilt; the pickle node stands for it and this holds its state.
struct Rebuilt {
  enum class What : std::uint8_t { kArray, kDType } what = What::kArray;
  DTypeInfo dtype;
  NpyArray array;
  bool filled = false;
};

class NumpyUnpickler {
 public:
  explicit NumpyUnpickler(std::string name) : name_(std::move(name)) {}

  NpzFile run(std::span<const std::uint8_t> bytes) {
    detail::PickleHooks hooks;
    hooks.find_class = [this](const std::string& module, const std::string& name) { return find_class(module, name); };
    hooks.persistent_load = [this](const PickleRef&) -> PickleRef {
      fail(ErrorKind::kUnsupported, "persistent ids (a torch file? use the checkpoint reader)");
    };
    hooks.call = [this](const PickleRef& callable, const PickleRef& args) { return call(callable, args); };
    hooks.build = [this](const PickleRef& object, const PickleRef& state) { return build(object, state); };
    const PickleRef root = detail::unpickle(bytes, name_, hooks);
    if (root->kind != Kind::kDict) {
      fail(ErrorKind::kFormat, std::string("expected a dict of arrays at the top, got a ") +
                                   std::string(detail::kind_name(root->kind)));
    }
    NpzFile out(name_);
    for (const auto& [key, value] : root->pairs) {
      if (key->kind != Kind::kString && key->kind != Kind::kBytes) continue;
      if (auto array = to_array(value)) out.set(key->text, std::move(*array));
    }
    return out;
  }

 private:
  [[noreturn]] void fail(ErrorKind kind, const std::string& message) const { throw Error(kind, name_ + ": " + message); }

  static bool is_numpy_module(const std::string& module) {
    return module == "numpy" || module == "numpy.core.multiarray" || module == "numpy._core.multiarray" ||
           module == "numpy.core.numeric" || module == "numpy._core.numeric";
  }

  PickleRef find_class(const std::string& module, const std::string& name) {
    const bool numpy = is_numpy_module(module) &&
                       (name == "_reconstruct" || name == "ndarray" || name == "dtype" || name == "scalar" ||
                        name == "_frombuffer");
    const bool builtin = (module == "_codecs" && name == "encode") ||
                         ((module == "collections") && name == "OrderedDict");
    if (!numpy && !builtin) {
      fail(ErrorKind::kUnsupported, "unsupported global '" + module + "." + name +
                                        "' (robustcap reads dicts of NumPy arrays, numbers and strings only)");
    }
    auto g = PickleNode::make(Kind::kGlobal);
    g->text = name == "OrderedDict" ? "OrderedDict" : name;
    return g;
  }

  Rebuilt* rebuilt(const PickleRef& node) {
    const auto it = rebuilt_.find(node.get());
    return it == rebuilt_.end() ? nullptr : &it->second;
  }

  PickleRef make_rebuilt(Rebuilt::What what) {
    auto node = PickleNode::make(Kind::kGlobal);
    node->text = what == Rebuilt::What::kArray ? "ndarray instance" : "dtype instance";
    rebuilt_[node.get()].what = what;
    keep_.push_back(node);
    return node;
  }

  DTypeInfo parse_descr(const std::string& descr) const {
    // 'f8', '<f8', '>i4', '|u1', 'b1', '?'
    std::string d = descr;
    bool big = false;
    if (!d.empty() && (d[0] == '<' || d[0] == '>' || d[0] == '|' || d[0] == '=')) {
      big = d[0] == '>';
      d = d.substr(1);
    }
    static const std::unordered_map<std::string, std::pair<DType, std::size_t>> known = {
        {"f4", {DType::kF4, 4}}, {"f8", {DType::kF8, 8}}, {"i1", {DType::kI1, 1}}, {"i2", {DType::kI2, 2}},
        {"i4", {DType::kI4, 4}}, {"i8", {DType::kI8, 8}}, {"u1", {DType::kU1, 1}}, {"u2", {DType::kU2, 2}},
        {"u4", {DType::kU4, 4}}, {"u8", {DType::kU8, 8}}, {"b1", {DType::kB1, 1}}, {"?", {DType::kB1, 1}}};
    const auto it = known.find(d);
    if (it == known.end()) fail(ErrorKind::kUnsupported, "unsupported array dtype '" + descr + "'");
    return {it->second.first, it->second.second, big && it->second.second > 1};
  }

  const std::string& text_of(const PickleRef& node, const char* what) const {
    if (node->kind != Kind::kString && node->kind != Kind::kBytes) fail(ErrorKind::kFormat, std::string(what) + " is not a string");
    return node->text;
  }

  // `_codecs.encode(text, 'latin1')`: the UTF-8 text's code points, each one byte.
  PickleRef latin1_encode(const PickleRef& args) const {
    if (args->items.size() != 2) fail(ErrorKind::kFormat, "_codecs.encode expects (text, encoding)");
    const std::string& utf8 = text_of(args->items[0], "_codecs.encode's text");
    const std::string& encoding = text_of(args->items[1], "_codecs.encode's encoding");
    if (encoding != "latin1" && encoding != "latin-1" && encoding != "iso-8859-1") {
      fail(ErrorKind::kUnsupported, "_codecs.encode with encoding '" + encoding + "' (expected latin1)");
    }
    auto out = PickleNode::make(Kind::kBytes);
    out->text.reserve(utf8.size());
    for (std::size_t i = 0; i < utf8.size();) {
      const auto c = static_cast<unsigned char>(utf8[i]);
      if (c < 0x80) {
        out->text.push_back(static_cast<char>(c));
        ++i;
      } else if ((c & 0xE0) == 0xC0 && i + 1 < utf8.size()) {
        const unsigned code = ((c & 0x1Fu) << 6) | (static_cast<unsigned char>(utf8[i + 1]) & 0x3Fu);
        if (code > 0xFF) fail(ErrorKind::kFormat, "latin1 text holds a character above U+00FF");
        out->text.push_back(static_cast<char>(code));
        i += 2;
      } else {
        fail(ErrorKind::kFormat, "latin1 text holds a character above U+00FF");
      }
    }
    return out;
  }

  std::vector<std::int64_t> shape_of(const PickleRef& node) const {
    std::vector<std::int64_t> shape;
    if (node->kind == Kind::kInt) return {node->integer};
    if (node->kind != Kind::kTuple && node->kind != Kind::kList) fail(ErrorKind::kFormat, "array shape is not a tuple");
    for (const auto& item : node->items) {
      if (item->kind != Kind::kInt || item->integer < 0) fail(ErrorKind::kFormat, "array shape holds a non-integer or a negative size");
      shape.push_back(item->integer);
    }
    return shape;
  }

  // Fills `array` from raw bytes in the given order and byte order.
  void fill(NpyArray& array, const DTypeInfo& dtype, std::vector<std::int64_t> shape, bool fortran,
            const std::string& raw) const {
    std::uint64_t count = 1;
    for (const auto n : shape) {
      if (!detail::checked_mul(count, static_cast<std::uint64_t>(n), count)) fail(ErrorKind::kFormat, "array size overflows");
    }
    std::uint64_t bytes = 0;
    if (!detail::checked_mul(count, dtype.item_size, bytes) || bytes != raw.size()) {
      fail(ErrorKind::kFormat, "array of shape " + shape_text(shape) + " needs " + std::to_string(count * dtype.item_size) +
                                   " bytes of data, got " + std::to_string(raw.size()));
    }
    array.dtype = dtype.dtype;
    array.item_size = dtype.item_size;
    array.shape = shape;
    array.data.assign(raw.begin(), raw.end());
    const std::size_t es = dtype.item_size;
    if (dtype.big_endian) {
      for (std::size_t i = 0; i < count; ++i) std::reverse(array.data.begin() + i * es, array.data.begin() + (i + 1) * es);
    }
    if (fortran && shape.size() > 1) {
      // Element (i0, ..., ik) sits at sum i_j * prod_{l<j} n_l in Fortran order.
      std::vector<std::uint8_t> c_order(array.data.size());
      std::vector<std::int64_t> index(shape.size(), 0);
      for (std::uint64_t i = 0; i < count; ++i) {
        std::uint64_t src = 0, stride = 1;
        for (std::size_t k = 0; k < shape.size(); ++k) {
          src += static_cast<std::uint64_t>(index[k]) * stride;
          stride *= static_cast<std::uint64_t>(shape[k]);
        }
        std::memcpy(c_order.data() + i * es, array.data.data() + src * es, es);
        for (std::size_t k = shape.size(); k-- > 0;) {
          if (++index[k] < shape[k]) break;
          index[k] = 0;
        }
      }
      array.data = std::move(c_order);
    }
  }

  static std::string shape_text(const std::vector<std::int64_t>& shape) {
    std::string s = "(";
    for (std::size_t k = 0; k < shape.size(); ++k) s += (k ? ", " : "") + std::to_string(shape[k]);
    return s + (shape.size() == 1 ? ",)" : ")");
  }

  const DTypeInfo& dtype_of(const PickleRef& node) {
    const Rebuilt* r = rebuilt(node);
    if (!r || r->what != Rebuilt::What::kDType) fail(ErrorKind::kFormat, "array dtype is not a numpy dtype");
    return r->dtype;
  }

  PickleRef call(const PickleRef& callable, const PickleRef& args) {
    if (callable->kind != Kind::kGlobal) fail(ErrorKind::kFormat, "calling something that is not a function");
    const std::string& fn = callable->text;
    const auto& a = args->items;
    if (fn == "_reconstruct") return make_rebuilt(Rebuilt::What::kArray);  // filled by BUILD
    if (fn == "dtype") {
      if (a.empty()) fail(ErrorKind::kFormat, "dtype() without a type string");
      auto node = make_rebuilt(Rebuilt::What::kDType);
      rebuilt(node)->dtype = parse_descr(text_of(a[0], "dtype's type string"));
      return node;
    }
    if (fn == "encode") return latin1_encode(args);
    if (fn == "OrderedDict") {
      auto dict = PickleNode::make(Kind::kDict);
      if (!a.empty() && a[0]->kind == Kind::kList) {
        for (const auto& pair : a[0]->items) {
          if ((pair->kind != Kind::kTuple && pair->kind != Kind::kList) || pair->items.size() != 2) {
            fail(ErrorKind::kFormat, "OrderedDict argument is not a list of pairs");
          }
          dict->pairs.emplace_back(pair->items[0], pair->items[1]);
        }
      }
      return dict;
    }
    if (fn == "scalar") {  // numpy.core.multiarray.scalar(dtype, bytes): a NumPy scalar, as a 0-d array
      if (a.size() != 2) fail(ErrorKind::kFormat, "scalar() expects (dtype, bytes)");
      auto node = make_rebuilt(Rebuilt::What::kArray);
      Rebuilt& r = *rebuilt(node);
      fill(r.array, dtype_of(a[0]), {}, false, text_of(a[1], "scalar's bytes"));
      r.filled = true;
      return node;
    }
    if (fn == "_frombuffer") {  // protocol 5: (buffer, dtype, shape, order)
      if (a.size() != 4) fail(ErrorKind::kFormat, "_frombuffer expects (buffer, dtype, shape, order)");
      auto node = make_rebuilt(Rebuilt::What::kArray);
      Rebuilt& r = *rebuilt(node);
      fill(r.array, dtype_of(a[1]), shape_of(a[2]), text_of(a[3], "_frombuffer's order") == "F",
           text_of(a[0], "_frombuffer's buffer"));
      r.filled = true;
      return node;
    }
    fail(ErrorKind::kUnsupported, "'" + fn + "' cannot be called");
  }

  PickleRef build(const PickleRef& object, const PickleRef& state) {
    Rebuilt* r = rebuilt(object);
    if (!r) return object;  // e.g. an OrderedDict's attributes: nothing robustcap reads
    if (state->kind != Kind::kTuple) fail(ErrorKind::kFormat, "numpy state is not a tuple");
    const auto& s = state->items;
    if (r->what == Rebuilt::What::kDType) {
      // (version, byte order, subarray, names, fields, elsize, alignment, flags)
      if (s.size() >= 2 && (s[1]->kind == Kind::kString || s[1]->kind == Kind::kBytes)) {
        r->dtype.big_endian = s[1]->text == ">" && r->dtype.item_size > 1;
      }
      if (s.size() >= 4 && s[3]->kind != Kind::kNone) fail(ErrorKind::kUnsupported, "structured dtypes");
      return object;
    }
    // (version, shape, dtype, is_fortran, raw data)
    if (s.size() != 5) fail(ErrorKind::kFormat, "ndarray state has " + std::to_string(s.size()) + " items, expected 5");
    if (s[4]->kind == Kind::kList) fail(ErrorKind::kUnsupported, "arrays of Python objects");
    const bool fortran = s[3]->kind == Kind::kBool ? s[3]->flag : (s[3]->kind == Kind::kInt && s[3]->integer != 0);
    fill(r->array, dtype_of(s[2]), shape_of(s[1]), fortran, text_of(s[4], "ndarray data"));
    r->filled = true;
    return object;
  }

  std::optional<NpyArray> to_array(const PickleRef& value) {
    if (const Rebuilt* r = rebuilt(value); r && r->what == Rebuilt::What::kArray) {
      if (!r->filled) fail(ErrorKind::kFormat, "an ndarray was never given its data");
      return r->array;
    }
    switch (value->kind) {
      case Kind::kInt: return NpyArray::from_i64({}, std::span(&value->integer, 1));
      case Kind::kFloat: return NpyArray::scalar_f64(value->real);
      case Kind::kBool: return NpyArray::scalar_bool(value->flag);
      case Kind::kString: return NpyArray::from_string(value->text);
      default: return std::nullopt;
    }
  }

  std::string name_;
  std::unordered_map<const PickleNode*, Rebuilt> rebuilt_;
  std::vector<PickleRef> keep_;  // keeps the nodes alive so their addresses stay unique
};

}  // namespace

NpzFile parse_numpy_pickle(std::span<const std::uint8_t> bytes, std::string_view name) {
  return NumpyUnpickler(std::string(name)).run(bytes);
}

NpzFile read_numpy_pickle(const std::filesystem::path& path) {
  const auto bytes = detail::read_file_bytes(path);
  return parse_numpy_pickle(bytes, path.string());
}

}  // namespace robustcap::io
