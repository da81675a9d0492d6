// torch.save zip archives without libtorch: <archive>/data.pkl is unpickled with hooks that know the
// few globals a checkpoint needs; storages are the entries <archive>/data/<key>.
#include "robustcap/io/torch_checkpoint.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <set>
#include <unordered_map>

#include "io/byte_io.h"
#include "io/pickle.h"
#include "io/zip_reader.h"
#include "robustcap/base/error.h"

namespace robustcap::io {
namespace {

using detail::PickleNode;
using detail::PickleRef;
using Kind = PickleNode::Kind;

std::size_t element_size(TorchDType dtype) noexcept {
  switch (dtype) {
    case TorchDType::kFloat64:
    case TorchDType::kInt64: return 8;
    case TorchDType::kFloat32:
    case TorchDType::kInt32: return 4;
    case TorchDType::kFloat16:
    case TorchDType::kBFloat16:
    case TorchDType::kInt16: return 2;
    case TorchDType::kInt8:
    case TorchDType::kUInt8:
    case TorchDType::kBool: return 1;
  }
  return 1;
}

// torch.<Name>Storage -> element type (torch/storage.py's legacy typed storages, which torch.save
// records as the storage type of every persistent id).
const std::map<std::string, TorchDType>& storage_types() {
  static const std::map<std::string, TorchDType> types = {
      {"FloatStorage", TorchDType::kFloat32}, {"HalfStorage", TorchDType::kFloat16},
      {"DoubleStorage", TorchDType::kFloat64}, {"BFloat16Storage", TorchDType::kBFloat16},
      {"LongStorage", TorchDType::kInt64},    {"IntStorage", TorchDType::kInt32},
      {"ShortStorage", TorchDType::kInt16},   {"CharStorage", TorchDType::kInt8},
      {"ByteStorage", TorchDType::kUInt8},    {"BoolStorage", TorchDType::kBool},
  };
  return types;
}

constexpr std::string_view kOrderedDict = "collections.OrderedDict";
constexpr std::string_view kRebuildTensorV2 = "torch._utils._rebuild_tensor_v2";
constexpr std::string_view kRebuildParameter = "torch._utils._rebuild_parameter";
constexpr std::string_view kRebuildParameterWithState = "torch._utils._rebuild_parameter_with_state";

struct Storage {
  TorchDType dtype = TorchDType::kFloat32;
  std::string device;
  std::string entry;
  std::int64_t numel = 0;
  std::vector<std::uint8_t> bytes;
};

// Holds the archive while unpickling; storages load on first use and are shared by their views.
class CheckpointReader {
 public:
  CheckpointReader(std::span<const std::uint8_t> file_bytes, std::string name)
      : name_(std::move(name)), zip_(file_bytes, name_) {
    std::int64_t pkl = -1;
    for (std::size_t i = 0; i < zip_.entry_count(); ++i) {
      const std::string& entry = zip_.entry_name(i);
      // torch.save names the folder after the file stem ("archive" since torch 1.9 in some paths);
      // the pickle is <folder>/data.pkl exactly one level down.
      const std::string_view suffix = "/data.pkl";
      if (entry.size() > suffix.size() && entry.ends_with(suffix) &&
          entry.find('/') == entry.size() - suffix.size()) {
        pkl = static_cast<std::int64_t>(i);
        prefix_ = entry.substr(0, entry.size() - std::string_view("data.pkl").size());
        break;
      }
    }
    if (pkl < 0) {
      throw Error(ErrorKind::kFormat, name_ + ": no <archive>/data.pkl entry: not a torch.save file (has " +
                                          std::to_string(zip_.entry_count()) + " entries)");
    }
    pkl_index_ = static_cast<std::size_t>(pkl);
    const std::int64_t byteorder = zip_.find(prefix_ + "byteorder");
    if (byteorder >= 0) {
      const auto order = zip_.read(static_cast<std::size_t>(byteorder));
      if (std::string(order.begin(), order.end()) != "little") {
        throw Error(ErrorKind::kUnsupported, name_ + ": big-endian checkpoint (" + prefix_ +
                                                 "byteorder is not 'little')");
      }
    }
  }

  PyObjectPtr read() {
    const auto pickle = zip_.read(pkl_index_);
    detail::PickleHooks hooks;
    hooks.find_class = [this](const std::string& module, const std::string& name) { return find_class(module, name); };
    hooks.persistent_load = [this](const PickleRef& pid) { return persistent_load(pid); };
    hooks.call = [this](const PickleRef& callable, const PickleRef& args) { return call(callable, args); };
    const PickleRef root = detail::unpickle(pickle, name_ + ": " + zip_.entry_name(pkl_index_), hooks);
    std::unordered_map<const PickleNode*, PyObjectPtr> done;
    std::set<const PickleNode*> active;
    return convert(root, done, active, 0);
  }

 private:
  [[noreturn]] void fail(ErrorKind kind, const std::string& message) const { throw Error(kind, name_ + ": " + message); }

  PickleRef find_class(const std::string& module, const std::string& name) {
    const std::string full = module + "." + name;
    const bool known = full == kOrderedDict || full == kRebuildTensorV2 || full == kRebuildParameter ||
                       full == kRebuildParameterWithState || (module == "torch" && storage_types().contains(name));
    if (!known) {
      fail(ErrorKind::kUnsupported, "unsupported global '" + full +
                                        "' in the pickle (robustcap reads tensors, dicts, OrderedDicts, lists, "
                                        "tuples, numbers and strings only)");
    }
    auto g = PickleNode::make(Kind::kGlobal);
    g->text = full;
    return g;
  }

  PickleRef persistent_load(const PickleRef& pid) {
    // ('storage', storage_type, key, location, numel)
    if (pid->kind != Kind::kTuple || pid->items.size() != 5 || pid->items[0]->kind != Kind::kString ||
        pid->items[0]->text != "storage") {
      fail(ErrorKind::kFormat, "persistent id is not ('storage', type, key, location, numel)");
    }
    const auto& type = pid->items[1];
    const auto& key = pid->items[2];
    const auto& location = pid->items[3];
    const auto& numel = pid->items[4];
    if (type->kind != Kind::kGlobal || !type->text.starts_with("torch.")) fail(ErrorKind::kFormat, "storage type is not a torch storage class");
    const auto dtype_it = storage_types().find(type->text.substr(6));
    if (dtype_it == storage_types().end()) fail(ErrorKind::kUnsupported, "unsupported storage type '" + type->text + "'");
    if (key->kind != Kind::kString || location->kind != Kind::kString || numel->kind != Kind::kInt || numel->integer < 0) {
      fail(ErrorKind::kFormat, "persistent id has a malformed key, location or numel");
    }
    const std::string& device = location->text;
    if (device != "cpu" && !device.starts_with("cuda")) {
      fail(ErrorKind::kUnsupported, "storage " + key->text + " is on device '" + device + "' (expected cpu or cuda:N)");
    }
    auto& cached = storages_[key->text];
    if (!cached) {
      auto storage = std::make_shared<Storage>();
      storage->dtype = dtype_it->second;
      storage->device = device;
      storage->numel = numel->integer;
      storage->entry = prefix_ + "data/" + key->text;
      const std::int64_t index = zip_.find(storage->entry);
      if (index < 0) fail(ErrorKind::kMissing, "storage entry '" + storage->entry + "' is missing from the archive");
      storage->bytes = zip_.read(static_cast<std::size_t>(index));
      const std::uint64_t needed = static_cast<std::uint64_t>(storage->numel) * element_size(storage->dtype);
      if (storage->bytes.size() < needed) {
        fail(ErrorKind::kFormat, storage->entry + " is " + std::to_string(storage->bytes.size()) + " bytes, expected " +
                                     std::to_string(needed) + " for " + std::to_string(storage->numel) + " elements of " +
                                     type->text);
      }
      cached = storage;
    }
    auto node = PickleNode::make(Kind::kStorage);
    node->payload = cached;
    return node;
  }

  std::vector<std::int64_t> int_tuple(const PickleRef& v, const char* what) const {
    if (v->kind != Kind::kTuple && v->kind != Kind::kList) fail(ErrorKind::kFormat, std::string("tensor ") + what + " is not a tuple");
    std::vector<std::int64_t> out;
    for (const auto& item : v->items) {
      if (item->kind != Kind::kInt) fail(ErrorKind::kFormat, std::string("tensor ") + what + " holds a non-integer");
      out.push_back(item->integer);
    }
    return out;
  }

  PickleRef rebuild_tensor(const std::vector<PickleRef>& args) {
    if (args.size() < 4 || args[0]->kind != Kind::kStorage || args[1]->kind != Kind::kInt) {
      fail(ErrorKind::kFormat, "_rebuild_tensor_v2 expects (storage, offset, size, stride, ...)");
    }
    const auto& storage = *std::static_pointer_cast<const Storage>(args[0]->payload);
    const std::int64_t offset = args[1]->integer;
    const auto size = int_tuple(args[2], "size");
    const auto stride = int_tuple(args[3], "stride");
    if (size.size() != stride.size()) {
      fail(ErrorKind::kFormat, "tensor size " + shape_string(size) + " and stride " + shape_string(stride) + " differ in rank");
    }
    auto node = PickleNode::make(Kind::kTensor);
    TorchTensor& t = node->tensor;
    t.dtype = storage.dtype;
    t.device = storage.device;
    t.shape = size;
    std::uint64_t numel = 1;
    std::int64_t last = offset;  // highest element index the view touches
    for (std::size_t k = 0; k < size.size(); ++k) {
      if (size[k] < 0 || stride[k] < 0) fail(ErrorKind::kFormat, "tensor with negative size or stride " + shape_string(stride));
      if (!detail::checked_mul(numel, static_cast<std::uint64_t>(size[k]), numel)) fail(ErrorKind::kFormat, "tensor size overflows");
      if (size[k] > 0) last += (size[k] - 1) * stride[k];
    }
    if (offset < 0 || (numel > 0 && last >= storage.numel)) {
      fail(ErrorKind::kFormat, "tensor of size " + shape_string(size) + ", stride " + shape_string(stride) + ", offset " +
                                   std::to_string(offset) + " reaches element " + std::to_string(last) + " of " +
                                   storage.entry + ", which has " + std::to_string(storage.numel));
    }
    const std::size_t es = element_size(t.dtype);
    t.data.resize(static_cast<std::size_t>(numel) * es);
    // Gather in row-major order of `size`, whatever the strides (views, transposes, offsets).
    std::vector<std::int64_t> index(size.size(), 0);
    for (std::uint64_t i = 0; i < numel; ++i) {
      std::int64_t src = offset;
      for (std::size_t k = 0; k < size.size(); ++k) src += index[k] * stride[k];
      std::memcpy(t.data.data() + i * es, storage.bytes.data() + static_cast<std::size_t>(src) * es, es);
      for (std::size_t k = size.size(); k-- > 0;) {
        if (++index[k] < size[k]) break;
        index[k] = 0;
      }
    }
    return node;
  }

  PickleRef call(const PickleRef& callable, const PickleRef& args) {
    if (callable->kind != Kind::kGlobal) fail(ErrorKind::kFormat, std::string("calling a ") + std::string(detail::kind_name(callable->kind)));
    const std::string& fn = callable->text;
    if (fn == kOrderedDict) {
      auto dict = PickleNode::make(Kind::kDict);
      if (args->items.empty()) return dict;
      // OrderedDict([(k, v), ...])
      if (args->items.size() == 1 && args->items[0]->kind == Kind::kList) {
        for (const auto& pair : args->items[0]->items) {
          if ((pair->kind != Kind::kTuple && pair->kind != Kind::kList) || pair->items.size() != 2) {
            fail(ErrorKind::kFormat, "OrderedDict argument is not a list of pairs");
          }
          dict->pairs.emplace_back(pair->items[0], pair->items[1]);
        }
        return dict;
      }
      fail(ErrorKind::kFormat, "OrderedDict called with unexpected arguments");
    }
    if (fn == kRebuildTensorV2) return rebuild_tensor(args->items);
    if (fn == kRebuildParameter || fn == kRebuildParameterWithState) {
      // Parameter(data, requires_grad, backward_hooks[, state]): the data is the tensor.
      if (args->items.empty() || args->items[0]->kind != Kind::kTensor) fail(ErrorKind::kFormat, fn + " expects a tensor");
      return args->items[0];
    }
    fail(ErrorKind::kUnsupported, "'" + fn + "' cannot be called (it is a storage type)");
  }

  PyObjectPtr convert(const PickleRef& node, std::unordered_map<const PickleNode*, PyObjectPtr>& done,
                      std::set<const PickleNode*>& active, int depth) const {
    if (const auto it = done.find(node.get()); it != done.end()) return it->second;
    if (depth > 1000 || active.contains(node.get())) fail(ErrorKind::kUnsupported, "self-referencing or too deeply nested object");
    active.insert(node.get());
    auto out = std::make_shared<PyObject>();
    switch (node->kind) {
      case Kind::kNone: out->value = PyNone{}; break;
      case Kind::kBool: out->value = node->flag; break;
      case Kind::kInt: out->value = node->integer; break;
      case Kind::kFloat: out->value = node->real; break;
      case Kind::kString:
      case Kind::kBytes: out->value = node->text; break;
      case Kind::kList: {
        PyList list;
        for (const auto& item : node->items) list.push_back(convert(item, done, active, depth + 1));
        out->value = std::move(list);
        break;
      }
      case Kind::kTuple: {
        PyTuple tuple;
        for (const auto& item : node->items) tuple.items.push_back(convert(item, done, active, depth + 1));
        out->value = std::move(tuple);
        break;
      }
      case Kind::kDict: {
        PyDict dict;
        for (const auto& [k, v] : node->pairs) {
          dict.items.emplace_back(convert(k, done, active, depth + 1), convert(v, done, active, depth + 1));
        }
        out->value = std::move(dict);
        break;
      }
      case Kind::kTensor: out->value = node->tensor; break;
      case Kind::kGlobal:
      case Kind::kStorage:
        fail(ErrorKind::kUnsupported, std::string("a bare ") + std::string(detail::kind_name(node->kind)) +
                                          (node->kind == Kind::kGlobal ? " '" + node->text + "'" : std::string()) +
                                          " in the object tree");
    }
    active.erase(node.get());
    done.emplace(node.get(), out);
    return out;
  }

  std::string name_;
  detail::ZipReader zip_;
  std::string prefix_;
  std::size_t pkl_index_ = 0;
  std::map<std::string, std::shared_ptr<Storage>> storages_;
};

template <typename T, typename Out>
void widen(const TorchTensor& t, std::vector<Out>& out) {
  const std::size_t n = t.data.size() / sizeof(T);
  out.resize(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<Out>(detail::load_le<T>(t.data.data() + i * sizeof(T)));
}

template <typename Out>
std::vector<Out> convert_tensor(const TorchTensor& t) {
  std::vector<Out> out;
  switch (t.dtype) {
    case TorchDType::kFloat32: widen<float>(t, out); break;
    case TorchDType::kFloat64: widen<double>(t, out); break;
    case TorchDType::kInt64: widen<std::int64_t>(t, out); break;
    case TorchDType::kInt32: widen<std::int32_t>(t, out); break;
    case TorchDType::kInt16: widen<std::int16_t>(t, out); break;
    case TorchDType::kInt8: widen<std::int8_t>(t, out); break;
    case TorchDType::kUInt8: widen<std::uint8_t>(t, out); break;
    case TorchDType::kBool: {
      out.resize(t.data.size());
      for (std::size_t i = 0; i < out.size(); ++i) out[i] = t.data[i] != 0 ? Out{1} : Out{0};
      break;
    }
    case TorchDType::kFloat16:
    case TorchDType::kBFloat16: {
      out.resize(t.data.size() / 2);
      for (std::size_t i = 0; i < out.size(); ++i) {
        const auto bits = detail::load_le<std::uint16_t>(t.data.data() + 2 * i);
        out[i] = static_cast<Out>(t.dtype == TorchDType::kFloat16 ? detail::half_to_float(bits)
                                                                   : detail::bfloat16_to_float(bits));
      }
      break;
    }
  }
  return out;
}

bool is_zip(std::span<const std::uint8_t> bytes) {
  return bytes.size() >= 4 && bytes[0] == 'P' && bytes[1] == 'K' && (bytes[2] == 3 || bytes[2] == 5);
}

std::string_view py_type_name(const PyObject& o) {
  static constexpr std::string_view names[] = {"None", "bool", "int", "float", "str", "list", "tuple", "dict", "tensor"};
  return names[o.value.index()];
}

}  // namespace

std::int64_t TorchTensor::numel() const noexcept {
  std::int64_t n = 1;
  for (auto d : shape) n *= d;
  return n;
}

std::vector<float> TorchTensor::to_f32() const { return convert_tensor<float>(*this); }
std::vector<double> TorchTensor::to_f64() const { return convert_tensor<double>(*this); }
std::vector<std::int64_t> TorchTensor::to_i64() const {
  if (dtype == TorchDType::kFloat32 || dtype == TorchDType::kFloat64 || dtype == TorchDType::kFloat16 ||
      dtype == TorchDType::kBFloat16) {
    // Truncating floats silently would hide a wrong tensor; demand an integer or bool dtype.
    throw Error(ErrorKind::kDtype, "TorchTensor::to_i64: expected an integer or bool tensor, got a floating-point one");
  }
  return convert_tensor<std::int64_t>(*this);
}

PyObjectPtr PyObject::get(std::string_view key) const {
  const PyDict* dict = as_dict();
  if (dict == nullptr) return nullptr;
  for (const auto& [k, v] : dict->items) {
    if (const std::string* s = k->as_string(); s != nullptr && *s == key) return v;
  }
  return nullptr;
}

PyObjectPtr read_torch_file(const std::filesystem::path& path) {
  const auto bytes = detail::read_file_bytes(path);
  return parse_torch_file(bytes, path.string());
}

PyObjectPtr parse_torch_file(std::span<const std::uint8_t> bytes, std::string_view name_view) {
  const std::string name(name_view);
  if (!is_zip(bytes)) {
    if (bytes.size() >= 2 && bytes[0] == 0x80) {
      throw Error(ErrorKind::kUnsupported, name + ": legacy (pre-1.6, non-zip) torch.save format is not supported; "
                                                  "re-save it with torch.save(obj, path) from torch >= 1.6");
    }
    throw Error(ErrorKind::kFormat, name + ": not a torch.save zip archive (bad magic)");
  }
  CheckpointReader reader(bytes, name);
  return reader.read();
}

TensorMap read_torch_state_dict(const std::filesystem::path& path) {
  const std::string name = path.string();
  PyObjectPtr root = read_torch_file(path);
  if (PyObjectPtr nested = root->get("state_dict"); nested && nested->as_dict()) root = nested;
  const PyDict* dict = root->as_dict();
  if (dict == nullptr) {
    throw Error(ErrorKind::kFormat, name + ": expected a state dict (dict of name -> tensor), got a " +
                                        std::string(py_type_name(*root)));
  }
  TensorMap out;
  for (const auto& [key, value] : dict->items) {
    const std::string* key_text = key->as_string();
    if (key_text == nullptr) {
      throw Error(ErrorKind::kFormat, name + ": state dict key is a " + std::string(py_type_name(*key)) + ", expected a string");
    }
    const TorchTensor* tensor = value->as_tensor();
    if (tensor == nullptr) {
      throw Error(ErrorKind::kFormat, name + ": state dict entry '" + *key_text + "' is a " +
                                          std::string(py_type_name(*value)) + ", expected a tensor");
    }
    out[*key_text] = Tensor{tensor->shape, tensor->to_f32()};
  }
  return out;
}

}  // namespace robustcap::io
