#pragma once
// The safetensors format: 8-byte little-endian header length, a JSON header
// {"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, "__metadata__": {..}},
// then raw little-endian data. Reads F32, F16, BF16, F64 (converted to float); writes F32.
#include <filesystem>
#include <map>
#include <span>
#include <string>

#include "robustcap/io/tensor.h"

namespace robustcap::io {

struct SafetensorsFile {
  TensorMap tensors;
  std::map<std::string, std::string> metadata;  // "__metadata__" (string values only)
};

SafetensorsFile read_safetensors(const std::filesystem::path& path);
SafetensorsFile parse_safetensors(std::span<const std::uint8_t> bytes, std::string_view name);
void write_safetensors(const std::filesystem::path& path, const TensorMap& tensors,
                       const std::map<std::string, std::string>& metadata = {});

}  // namespace robustcap::io
