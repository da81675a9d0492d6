#pragma once
// The safetensors format: 8-byte little-endian header length, a JSON header
// {"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, "__metadata__": {..}},
// then raw little-endian data. Reads F32, F16, BF16, F64 (converted to float); writes F32.
#include <filesystem>
#include <map>
#include <span>
#include <set>
#include <string>

#include "robustcap/io/tensor.h"
#include "robustcap/io/tensor_view.h"

namespace robustcap::io {

struct SafetensorsFile {
  TensorMap tensors;
  std::map<std::string, std::string> metadata;  // "__metadata__" (string values only)
};

// Reads every tensor into io::Tensor values (converted to float32). Throws robustcap::Error naming
// the file (`name`), the tensor and what was expected and found.
SafetensorsFile read_safetensors(const std::filesystem::path& path);
SafetensorsFile parse_safetensors(std::span<const std::uint8_t> bytes, std::string_view name);
// The same tensors in place, without a copy: the file is mapped read-only and each tensor is a view
// of its bytes (as stored: F32, F16, BF16 or F64, possibly unaligned). Same checks and errors.
MappedTensors map_safetensors(const std::filesystem::path& path);
// Views into `bytes`, which must outlive them (owner is empty).
MappedTensors view_safetensors(std::span<const std::uint8_t> bytes, std::string_view name);
// Writes F32 tensors, except those named in `bf16_tensors`, stored as BF16 (each value rounded to
// the nearest bfloat16, ties to even: half the bytes; read back exactly as those rounded values).
void write_safetensors(const std::filesystem::path& path, const TensorMap& tensors,
                       const std::map<std::string, std::string>& metadata = {},
                       const std::set<std::string>& bf16_tensors = {});

}  // namespace robustcap::io
