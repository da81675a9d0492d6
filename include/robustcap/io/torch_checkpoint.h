#pragma once
// Reader for PyTorch's torch.save files without libtorch: the zip archive (<name>/data.pkl with
// <name>/data/<key> storages) and the pickle opcodes PyTorch writes (protocol 2). Tensors are
// rebuilt as torch._utils._rebuild_tensor_v2 does (storage, offset, size, stride), from float32,
// float16, float64, int64, int32, uint8 and bool storages, CPU or CUDA.
//
// General: read_torch_file returns the unpickled object tree (dicts, OrderedDicts, lists, tuples,
// numbers, strings, None, booleans, tensors), so the authors' dataset files (dicts of lists of
// tensors) load too. read_torch_state_dict flattens a state dict to float tensors.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "robustcap/io/tensor.h"
#include "robustcap/io/tensor_view.h"

namespace robustcap::io {

enum class TorchDType : std::uint8_t { kFloat32, kFloat16, kFloat64, kBFloat16, kInt64, kInt32, kInt16, kInt8, kUInt8, kBool };

// A tensor exactly as stored (contiguous copy in row-major order of `shape`).
struct TorchTensor {
  TorchDType dtype = TorchDType::kFloat32;
  std::vector<std::int64_t> shape;
  std::vector<std::uint8_t> data;  // numel * element size bytes, little-endian
  std::string device;              // "cpu", "cuda:0", ...

  std::int64_t numel() const noexcept;
  std::vector<float> to_f32() const;
  std::vector<double> to_f64() const;
  std::vector<std::int64_t> to_i64() const;
};

struct PyObject;
using PyObjectPtr = std::shared_ptr<const PyObject>;
struct PyNone {};
using PyList = std::vector<PyObjectPtr>;
struct PyTuple { std::vector<PyObjectPtr> items; };
// Keys in insertion order; keys are usually strings or ints.
struct PyDict { std::vector<std::pair<PyObjectPtr, PyObjectPtr>> items; };

struct PyObject {
  std::variant<PyNone, bool, std::int64_t, double, std::string, PyList, PyTuple, PyDict, TorchTensor> value;

  bool is_none() const noexcept { return std::holds_alternative<PyNone>(value); }
  const PyDict* as_dict() const noexcept { return std::get_if<PyDict>(&value); }
  const PyList* as_list() const noexcept { return std::get_if<PyList>(&value); }
  const PyTuple* as_tuple() const noexcept { return std::get_if<PyTuple>(&value); }
  const TorchTensor* as_tensor() const noexcept { return std::get_if<TorchTensor>(&value); }
  const std::string* as_string() const noexcept { return std::get_if<std::string>(&value); }
  // Dict lookup by string key; nullptr when absent or not a dict.
  PyObjectPtr get(std::string_view key) const;
};

// Throws robustcap::Error naming the file and, for pickle errors, the opcode and offset.
PyObjectPtr read_torch_file(const std::filesystem::path& path);
// The same from the bytes of a file; `name` is used in error messages.
PyObjectPtr parse_torch_file(std::span<const std::uint8_t> bytes, std::string_view name);
// A state dict (dict or OrderedDict of name -> tensor; nested {"state_dict": ...} also accepted),
// every tensor converted to float32.
TensorMap read_torch_state_dict(const std::filesystem::path& path);
// The same state dict in place, without copies: the file is mapped read-only and each float32,
// float16, bfloat16 or float64 tensor stored contiguously in an uncompressed entry (what torch.save
// writes) is a view of the mapped bytes, once the entry's CRC-32 is checked. Other tensors (in
// deflated entries, strided, integer or bool) are converted to float32 into buffers the result
// owns. Same errors as read_torch_state_dict.
MappedTensors map_torch_state_dict(const std::filesystem::path& path);
// The same from the bytes of a file, which must outlive the result; `name` is used in messages.
MappedTensors view_torch_state_dict(std::span<const std::uint8_t> bytes, std::string_view name);

}  // namespace robustcap::io
