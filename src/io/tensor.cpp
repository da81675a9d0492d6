#include "robustcap/io/tensor.h"

#include <bit>

#include "io/byte_io.h"
#include "io/mapped_file.h"
#include "robustcap/base/error.h"
#include "robustcap/io/tensor_view.h"

namespace robustcap::io {

std::string Tensor::shape_text() const { return shape_string(shape); }

std::size_t element_size(ViewDType dtype) noexcept {
  switch (dtype) {
    case ViewDType::kF32: return 4;
    case ViewDType::kF16:
    case ViewDType::kBF16: return 2;
    case ViewDType::kF64: return 8;
  }
  return 4;
}

std::string TensorView::shape_text() const { return shape_string(shape); }

bool TensorView::is_host_f32() const noexcept {
  return dtype == ViewDType::kF32 && (host_order || std::endian::native == std::endian::little);
}

void TensorView::to_f32(std::size_t first, std::size_t count, float* out) const noexcept {
  const std::uint8_t* p = bytes.data() + first * element_size(dtype);
  switch (dtype) {
    case ViewDType::kF32:
      if (is_host_f32()) {
        if (count > 0) std::memcpy(out, p, count * sizeof(float));
      } else {
        for (std::size_t i = 0; i < count; ++i) out[i] = detail::load_le<float>(p + 4 * i);
      }
      break;
    case ViewDType::kF64:
      for (std::size_t i = 0; i < count; ++i) out[i] = static_cast<float>(detail::load_le<double>(p + 8 * i));
      break;
    case ViewDType::kF16:
      for (std::size_t i = 0; i < count; ++i) out[i] = detail::half_to_float(detail::load_le<std::uint16_t>(p + 2 * i));
      break;
    case ViewDType::kBF16:
      for (std::size_t i = 0; i < count; ++i) out[i] = detail::bfloat16_to_float(detail::load_le<std::uint16_t>(p + 2 * i));
      break;
  }
}

std::vector<float> TensorView::to_f32() const {
  std::vector<float> out(bytes.size() / element_size(dtype));
  to_f32(0, out.size(), out.data());
  return out;
}

void TensorView::release() const noexcept {
  if (mapping != nullptr) mapping->release(bytes);
}

TensorViewMap view_tensors(const TensorMap& tensors) {
  TensorViewMap views;
  for (const auto& [name, t] : tensors) {
    TensorView v;
    v.shape = t.shape;
    v.dtype = ViewDType::kF32;
    v.host_order = true;
    v.bytes = {reinterpret_cast<const std::uint8_t*>(t.values.data()), t.values.size() * sizeof(float)};
    views.emplace(name, std::move(v));
  }
  return views;
}

}  // namespace robustcap::io
