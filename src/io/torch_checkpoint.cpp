// torch.save zip archives without libtorch: <archive>/data.pkl is unpickled with hooks that know the
// few globals a checkpoint needs; storages are the entries <archive>/data/<key>.
#include "robustcap/io/torch_checkpoint.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <optional>
#include <set>
#include <unordered_map>

#include "io/byte_io.h"
#include "io/mapped_file.h"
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
  std::vector<std::uint8_t> bytes;     // the entry decompressed, unless it is used in place
  std::span<const std::uint8_t> data;  // the storage's bytes: `bytes`, or the archive's own
};

// In place mode: a tensor as a view of its storage's bytes, or of values converted for it.
struct TensorViewPayload {
  TensorView view;
  std::shared_ptr<const Storage> storage;  // keeps `bytes` alive when the view points there
  std::vector<float> converted;            // strided or non-float tensors, as float32
};

// How storages and tensors are read: copied into TorchTensor values (the object tree of
// read_torch_file), or in place (map_torch_state_dict: stored entries used where they lie in the
// archive, tensors as TensorView payloads).
enum class Mode { kCopy, kInPlace };

// Holds the archive while unpickling; storages load on first use and are shared by their views.
class CheckpointReader {
 public:
  CheckpointReader(std::span<const std::uint8_t> file_bytes, std::string name, Mode mode = Mode::kCopy,
                   const detail::MappedFile* mapping = nullptr)
      : name_(std::move(name)), zip_(file_bytes, name_), mode_(mode), mapping_(mapping) {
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
    const PickleRef root = unpickle();
    std::unordered_map<const PickleNode*, PyObjectPtr> done;
    std::set<const PickleNode*> active;
    return convert(root, done, active, 0);
  }

  // The unpickled tree as it is (in place mode: tensors carry TensorViewPayloads).
  PickleRef unpickle() {
    const auto pickle = zip_.read(pkl_index_);
    detail::PickleHooks hooks;
    hooks.find_class = [this](const std::string& module, const std::string& name) { return find_class(module, name); };
    hooks.persistent_load = [this](const PickleRef& pid) { return persistent_load(pid); };
    hooks.call = [this](const PickleRef& callable, const PickleRef& args) { return call(callable, args); };
    return detail::unpickle(pickle, name_ + ": " + zip_.entry_name(pkl_index_), hooks);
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
      const auto entry_index = static_cast<std::size_t>(index);
      std::optional<std::span<const std::uint8_t>> in_place;
      if (mode_ == Mode::kInPlace) in_place = zip_.stored_bytes(entry_index);
      if (in_place) {
        // Checked here, once; then its pages leave the resident set until the packing reads them.
        zip_.check_crc(entry_index, *in_place);
        storage->data = *in_place;
        if (mapping_ != nullptr) mapping_->release(*in_place);
      } else {
        storage->bytes = zip_.read(entry_index);
        storage->data = storage->bytes;
      }
      const std::uint64_t needed = static_cast<std::uint64_t>(storage->numel) * element_size(storage->dtype);
      if (storage->data.size() < needed) {
        fail(ErrorKind::kFormat, storage->entry + " is " + std::to_string(storage->data.size()) + " bytes, expected " +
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
    // Row-major contiguous (what a parameter is): one block of the storage. Size-1 dimensions may
    // have any stride.
    bool contiguous = true;
    std::int64_t expected_stride = 1;
    for (std::size_t k = size.size(); k-- > 0;) {
      if (size[k] != 1 && stride[k] != expected_stride) contiguous = false;
      expected_stride *= size[k];
    }
    const std::span<const std::uint8_t> block =
        contiguous && numel > 0 ? storage.data.subspan(static_cast<std::size_t>(offset) * es, static_cast<std::size_t>(numel) * es)
                                : std::span<const std::uint8_t>();
    if (mode_ == Mode::kInPlace) {
      auto payload = std::make_shared<TensorViewPayload>();
      payload->view.shape = size;
      if (const auto view_dtype = float_view_dtype(storage.dtype); view_dtype && (contiguous || numel == 0)) {
        payload->view.dtype = *view_dtype;
        payload->view.bytes = block;
        payload->view.mapping = mapping_ != nullptr && mapping_->contains(block) ? mapping_ : nullptr;
        payload->storage = std::static_pointer_cast<const Storage>(args[0]->payload);
      } else {
        TorchTensor gathered;
        gathered.dtype = storage.dtype;
        gathered.shape = size;
        gather(storage, offset, size, stride, numel, contiguous, block, gathered.data);
        payload->converted = gathered.to_f32();
        payload->view.dtype = ViewDType::kF32;
        payload->view.host_order = true;
        payload->view.bytes = {reinterpret_cast<const std::uint8_t*>(payload->converted.data()),
                               payload->converted.size() * sizeof(float)};
      }
      node->payload = std::move(payload);
      return node;
    }
    gather(storage, offset, size, stride, numel, contiguous, block, t.data);
    return node;
  }

  // Float dtypes a TensorView can hold as they are stored.
  static std::optional<ViewDType> float_view_dtype(TorchDType dtype) noexcept {
    switch (dtype) {
      case TorchDType::kFloat32: return ViewDType::kF32;
      case TorchDType::kFloat16: return ViewDType::kF16;
      case TorchDType::kBFloat16: return ViewDType::kBF16;
      case TorchDType::kFloat64: return ViewDType::kF64;
      default: return std::nullopt;
    }
  }

  // The tensor's elements in row-major order of `size`, whatever the strides (views, transposes,
  // offsets); `block` is the contiguous case's bytes.
  static void gather(const Storage& storage, std::int64_t offset, const std::vector<std::int64_t>& size,
                     const std::vector<std::int64_t>& stride, std::uint64_t numel, bool contiguous,
                     std::span<const std::uint8_t> block, std::vector<std::uint8_t>& out) {
    const std::size_t es = element_size(storage.dtype);
    if (contiguous) {
      out.assign(block.begin(), block.end());
      return;
    }
    out.resize(static_cast<std::size_t>(numel) * es);
    std::vector<std::int64_t> index(size.size(), 0);
    for (std::uint64_t i = 0; i < numel; ++i) {
      std::int64_t src = offset;
      for (std::size_t k = 0; k < size.size(); ++k) src += index[k] * stride[k];
      std::memcpy(out.data() + i * es, storage.data.data() + static_cast<std::size_t>(src) * es, es);
      for (std::size_t k = size.size(); k-- > 0;) {
        if (++index[k] < size[k]) break;
        index[k] = 0;
      }
    }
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
  Mode mode_ = Mode::kCopy;
  const detail::MappedFile* mapping_ = nullptr;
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

void check_magic(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (is_zip(bytes)) return;
  if (bytes.size() >= 2 && bytes[0] == 0x80) {
    throw Error(ErrorKind::kUnsupported, name + ": legacy (pre-1.6, non-zip) torch.save format is not supported; "
                                                "re-save it with torch.save(obj, path) from torch >= 1.6");
  }
  throw Error(ErrorKind::kFormat, name + ": not a torch.save zip archive (bad magic)");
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
  check_magic(bytes, name);
  CheckpointReader reader(bytes, name);
  return reader.read();
}

namespace {

// The state dict of an in place read: root (or root["state_dict"]) as name -> tensor view.
MappedTensors state_dict_views(CheckpointReader& reader, const std::string& name) {
  PickleRef root = reader.unpickle();
  if (root->kind == Kind::kDict) {
    for (const auto& [k, v] : root->pairs) {
      if (k->kind == Kind::kString && k->text == "state_dict" && v->kind == Kind::kDict) {
        root = v;
        break;
      }
    }
  }
  if (root->kind != Kind::kDict) {
    throw Error(ErrorKind::kFormat, name + ": expected a state dict (dict of name -> tensor), got a " +
                                        std::string(detail::kind_name(root->kind)));
  }
  MappedTensors out;
  out.name = name;
  // The views point into the payloads (converted values, decompressed storages) or the archive.
  auto payloads = std::make_shared<std::vector<std::shared_ptr<const void>>>();
  for (const auto& [key, value] : root->pairs) {
    if (key->kind != Kind::kString) {
      throw Error(ErrorKind::kFormat, name + ": state dict key is a " + std::string(detail::kind_name(key->kind)) +
                                          ", expected a string");
    }
    if (value->kind != Kind::kTensor || !value->payload) {
      throw Error(ErrorKind::kFormat, name + ": state dict entry '" + key->text + "' is a " +
                                          std::string(detail::kind_name(value->kind)) + ", expected a tensor");
    }
    out.tensors[key->text] = std::static_pointer_cast<const TensorViewPayload>(value->payload)->view;
    payloads->push_back(value->payload);
  }
  out.owner = std::move(payloads);
  return out;
}

}  // namespace

MappedTensors view_torch_state_dict(std::span<const std::uint8_t> bytes, std::string_view name_view) {
  const std::string name(name_view);
  check_magic(bytes, name);
  CheckpointReader reader(bytes, name, Mode::kInPlace);
  return state_dict_views(reader, name);
}

MappedTensors map_torch_state_dict(const std::filesystem::path& path) {
  const std::string name = path.string();
  auto mapping = std::make_shared<const detail::MappedFile>(path);
  check_magic(mapping->bytes(), name);
  CheckpointReader reader(mapping->bytes(), name, Mode::kInPlace, mapping.get());
  MappedTensors out = state_dict_views(reader, name);
  // Keep the tree (payloads) and the mapping alive together.
  out.owner = std::make_shared<std::pair<std::shared_ptr<const void>, std::shared_ptr<const void>>>(out.owner, mapping);
  return out;
}

TensorMap read_torch_state_dict(const std::filesystem::path& path) {
  const MappedTensors views = map_torch_state_dict(path);
  TensorMap out;
  for (const auto& [key, view] : views.tensors) out[key] = Tensor{view.shape, view.to_f32()};
  return out;
}

}  // namespace robustcap::io
