#pragma once
// Tensors read in place: views of a weight file's tensor bytes where they lie (a file mapped into
// memory, a decompressed zip entry, another tensor's values), so loading a large checkpoint packs
// its weights straight from the file instead of copying them into io::Tensor values first.
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "robustcap/io/tensor.h"

namespace robustcap::io {

namespace detail {
class MappedFile;
}

// Element encodings of a view's bytes, little-endian (unless TensorView::host_order).
enum class ViewDType : std::uint8_t { kF32, kF16, kBF16, kF64 };
std::size_t element_size(ViewDType dtype) noexcept;

// A dense row-major tensor's bytes, borrowed: valid as long as what owns them (the MappedTensors
// or TensorMap it came from). The bytes may have any alignment.
struct TensorView {
  std::vector<std::int64_t> shape;
  ViewDType dtype = ViewDType::kF32;
  std::span<const std::uint8_t> bytes;              // numel() * element_size(dtype) bytes
  const detail::MappedFile* mapping = nullptr;      // the mapped file the bytes lie in, if any
  bool host_order = false;                          // bytes in the host's order (views of values in memory)

  std::int64_t numel() const noexcept {
    std::int64_t n = 1;
    for (auto d : shape) n *= d;
    return n;
  }
  std::string shape_text() const;  // "[2048,512]"
  // True when the bytes are float32 in the host's byte order: they may be copied as floats.
  bool is_host_f32() const noexcept;
  // Elements [first, first + count) as float32 (f16 and bf16 exactly, f64 rounded); the range must
  // lie inside the tensor.
  void to_f32(std::size_t first, std::size_t count, float* out) const noexcept;
  std::vector<float> to_f32() const;
  // The caller has finished reading the bytes: memory pages of a mapped file wholly inside them leave
  // the process's resident set (they are read from the file again if touched). No effect on bytes
  // that are not in a mapped file. Keeps the peak memory of a load near one copy of the weights.
  void release() const noexcept;
};

using TensorViewMap = std::map<std::string, TensorView>;

// Views of `tensors`' values (float32); `tensors` must outlive them and stay unchanged.
TensorViewMap view_tensors(const TensorMap& tensors);

// A weight file read in place: the views point into `owner` (the mapped file and any buffers the
// reader had to fill: deflated zip entries, strided tensors, integer tensors converted to float).
struct MappedTensors {
  std::string name;                             // the file, for messages
  TensorViewMap tensors;
  std::map<std::string, std::string> metadata;  // safetensors "__metadata__"; empty for .pt
  std::shared_ptr<const void> owner;
};

}  // namespace robustcap::io
