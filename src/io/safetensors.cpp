// safetensors: u64 little-endian header length N, N bytes of JSON, then the data buffer. Offsets in
// the header are relative to the start of the data buffer.
#include "robustcap/io/safetensors.h"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "io/byte_io.h"
#include "io/mapped_file.h"
#include "robustcap/base/error.h"

namespace robustcap::io {
namespace {

constexpr std::string_view kMetadataKey = "__metadata__";
// The reference implementation refuses headers above 100 MB; a larger one is a corrupt length.
constexpr std::uint64_t kMaxHeaderBytes = 100'000'000;

struct DTypeInfo {
  ViewDType dtype;
  std::size_t element_size;
};

[[noreturn]] void fail(ErrorKind kind, std::string_view name, const std::string& message) {
  throw Error(kind, std::string(name) + ": " + message);
}

DTypeInfo parse_dtype(const std::string& text, std::string_view name, const std::string& tensor) {
  if (text == "F32") return {ViewDType::kF32, 4};
  if (text == "F16") return {ViewDType::kF16, 2};
  if (text == "BF16") return {ViewDType::kBF16, 2};
  if (text == "F64") return {ViewDType::kF64, 8};
  fail(ErrorKind::kDtype, name, "tensor '" + tensor + "' has unsupported dtype '" + text +
                                    "' (expected F32, F16, BF16 or F64)");
}

struct Entry {
  std::string name;
  DTypeInfo info;
  std::vector<std::int64_t> shape;
  std::uint64_t begin = 0;
  std::uint64_t end = 0;
};

}  // namespace

MappedTensors view_safetensors(std::span<const std::uint8_t> bytes, std::string_view name) {
  if (bytes.size() < 8) {
    fail(ErrorKind::kFormat, name, "truncated: " + std::to_string(bytes.size()) +
                                       " bytes, expected at least the 8-byte header length");
  }
  const std::uint64_t header_len = detail::load_le<std::uint64_t>(bytes.data());
  if (header_len > bytes.size() - 8) {
    fail(ErrorKind::kFormat, name, "header length " + std::to_string(header_len) + " is beyond the file (" +
                                       std::to_string(bytes.size() - 8) + " bytes after the length)");
  }
  if (header_len > kMaxHeaderBytes) {
    fail(ErrorKind::kFormat, name, "header length " + std::to_string(header_len) + " exceeds the 100 MB limit");
  }
  const auto* header_begin = reinterpret_cast<const char*>(bytes.data() + 8);
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(header_begin, header_begin + header_len);
  } catch (const nlohmann::json::parse_error& e) {
    fail(ErrorKind::kFormat, name, std::string("header is not valid JSON (") + e.what() + ")");
  }
  if (!header.is_object()) fail(ErrorKind::kFormat, name, "header is not a JSON object");

  const std::span<const std::uint8_t> buffer = bytes.subspan(8 + static_cast<std::size_t>(header_len));
  MappedTensors file;
  file.name = std::string(name);
  std::vector<Entry> entries;
  for (const auto& [key, value] : header.items()) {
    if (key == kMetadataKey) {
      if (!value.is_object()) fail(ErrorKind::kFormat, name, "__metadata__ is not an object");
      for (const auto& [mkey, mvalue] : value.items()) {
        if (!mvalue.is_string()) {
          fail(ErrorKind::kFormat, name, "__metadata__ entry '" + mkey + "' is " + mvalue.type_name() +
                                             ", expected a string");
        }
        file.metadata[mkey] = mvalue.get<std::string>();
      }
      continue;
    }
    const std::string where = "tensor '" + key + "'";
    if (!value.is_object()) fail(ErrorKind::kFormat, name, where + " is " + value.type_name() + ", expected an object");
    const auto dtype_it = value.find("dtype");
    const auto shape_it = value.find("shape");
    const auto offsets_it = value.find("data_offsets");
    if (dtype_it == value.end() || shape_it == value.end() || offsets_it == value.end()) {
      fail(ErrorKind::kFormat, name, where + " lacks dtype, shape or data_offsets");
    }
    if (!dtype_it->is_string()) fail(ErrorKind::kFormat, name, where + ": dtype is not a string");
    Entry e;
    e.name = key;
    e.info = parse_dtype(dtype_it->get<std::string>(), name, key);
    if (!shape_it->is_array()) fail(ErrorKind::kFormat, name, where + ": shape is not an array");
    std::uint64_t numel = 1;
    for (const auto& d : *shape_it) {
      if (!d.is_number_unsigned()) {
        fail(ErrorKind::kFormat, name, where + ": shape " + shape_it->dump() + " has a non-integer or negative dimension");
      }
      const auto dim = d.get<std::uint64_t>();
      if (dim > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()) ||
          !detail::checked_mul(numel, dim, numel)) {
        fail(ErrorKind::kFormat, name, where + ": shape " + shape_it->dump() + " overflows");
      }
      e.shape.push_back(static_cast<std::int64_t>(dim));
    }
    if (!offsets_it->is_array() || offsets_it->size() != 2 || !(*offsets_it)[0].is_number_unsigned() ||
        !(*offsets_it)[1].is_number_unsigned()) {
      fail(ErrorKind::kFormat, name, where + ": data_offsets is " + offsets_it->dump() + ", expected [begin, end]");
    }
    e.begin = (*offsets_it)[0].get<std::uint64_t>();
    e.end = (*offsets_it)[1].get<std::uint64_t>();
    if (e.end < e.begin) {
      fail(ErrorKind::kFormat, name, where + ": data_offsets [" + std::to_string(e.begin) + ", " +
                                         std::to_string(e.end) + "] end before begin");
    }
    if (e.end > buffer.size()) {
      fail(ErrorKind::kFormat, name, where + ": data_offsets [" + std::to_string(e.begin) + ", " +
                                         std::to_string(e.end) + "] out of range (data buffer is " +
                                         std::to_string(buffer.size()) + " bytes)");
    }
    std::uint64_t needed = 0;
    if (!detail::checked_mul(numel, e.info.element_size, needed) || needed != e.end - e.begin) {
      fail(ErrorKind::kShape, name, where + ": shape " + shape_string(e.shape) + " of " + dtype_it->get<std::string>() +
                                        " needs " + std::to_string(numel * e.info.element_size) + " bytes, data_offsets span " +
                                        std::to_string(e.end - e.begin));
    }
    entries.push_back(std::move(e));
  }

  // Two tensors must never share bytes: an overlap means a corrupt or hand-edited header.
  std::vector<const Entry*> by_offset;
  for (const auto& e : entries) {
    if (e.end > e.begin) by_offset.push_back(&e);
  }
  std::sort(by_offset.begin(), by_offset.end(), [](const Entry* a, const Entry* b) { return a->begin < b->begin; });
  for (std::size_t i = 1; i < by_offset.size(); ++i) {
    if (by_offset[i]->begin < by_offset[i - 1]->end) {
      fail(ErrorKind::kFormat, name, "tensors '" + by_offset[i - 1]->name + "' [" + std::to_string(by_offset[i - 1]->begin) +
                                         ", " + std::to_string(by_offset[i - 1]->end) + ") and '" + by_offset[i]->name +
                                         "' [" + std::to_string(by_offset[i]->begin) + ", " +
                                         std::to_string(by_offset[i]->end) + ") overlap");
    }
  }

  for (auto& e : entries) {
    TensorView v;
    v.shape = std::move(e.shape);
    v.dtype = e.info.dtype;
    v.bytes = buffer.subspan(static_cast<std::size_t>(e.begin), static_cast<std::size_t>(e.end - e.begin));
    file.tensors.emplace(std::move(e.name), std::move(v));
  }
  return file;
}

namespace {

SafetensorsFile copy_out(const MappedTensors& views) {
  SafetensorsFile file;
  file.metadata = views.metadata;
  for (const auto& [tensor_name, v] : views.tensors) file.tensors.emplace(tensor_name, Tensor{v.shape, v.to_f32()});
  return file;
}

}  // namespace

SafetensorsFile parse_safetensors(std::span<const std::uint8_t> bytes, std::string_view name) {
  return copy_out(view_safetensors(bytes, name));
}

MappedTensors map_safetensors(const std::filesystem::path& path) {
  auto mapping = std::make_shared<const detail::MappedFile>(path);
  MappedTensors file = view_safetensors(mapping->bytes(), path.string());
  for (auto& [tensor_name, v] : file.tensors) v.mapping = mapping.get();
  file.owner = std::move(mapping);
  return file;
}

SafetensorsFile read_safetensors(const std::filesystem::path& path) { return copy_out(map_safetensors(path)); }

void write_safetensors(const std::filesystem::path& path, const TensorMap& tensors,
                       const std::map<std::string, std::string>& metadata, const std::set<std::string>& bf16_tensors) {
  for (const std::string& name : bf16_tensors) {
    if (!tensors.count(name)) throw Error(ErrorKind::kValue, path.string() + ": no tensor '" + name + "' to store as BF16");
  }
  // nlohmann::ordered_json keeps the tensors in TensorMap (sorted) order, which is also data order.
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json meta = nlohmann::ordered_json::object();
    for (const auto& [key, value] : metadata) meta[key] = value;
    header[std::string(kMetadataKey)] = std::move(meta);
  }
  std::uint64_t offset = 0;
  for (const auto& [tensor_name, tensor] : tensors) {
    if (tensor_name == kMetadataKey) {
      throw Error(ErrorKind::kValue, path.string() + ": a tensor may not be named __metadata__");
    }
    for (auto d : tensor.shape) {
      if (d < 0) throw Error(ErrorKind::kShape, path.string() + ": tensor '" + tensor_name + "' has negative shape " + tensor.shape_text());
    }
    if (static_cast<std::uint64_t>(tensor.numel()) != tensor.values.size()) {
      throw Error(ErrorKind::kShape, path.string() + ": tensor '" + tensor_name + "' shape " + tensor.shape_text() +
                                         " needs " + std::to_string(tensor.numel()) + " values, got " +
                                         std::to_string(tensor.values.size()));
    }
    const bool bf16 = bf16_tensors.count(tensor_name) > 0;
    const std::uint64_t bytes = tensor.values.size() * (bf16 ? sizeof(std::uint16_t) : sizeof(float));
    header[tensor_name] = {{"dtype", bf16 ? "BF16" : "F32"}, {"shape", tensor.shape}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  std::string text = header.dump();
  // Pad with spaces to 8 bytes so the data buffer is aligned for f64 (as the reference writer does).
  text.append((8 - text.size() % 8) % 8, ' ');

  std::vector<std::uint8_t> out(8 + text.size() + offset);
  const std::uint64_t header_len = text.size();
  std::memcpy(out.data(), &header_len, 8);
  std::memcpy(out.data() + 8, text.data(), text.size());
  std::uint8_t* cursor = out.data() + 8 + text.size();
  for (const auto& [tensor_name, tensor] : tensors) {
    if (tensor.values.empty()) continue;
    if (bf16_tensors.count(tensor_name)) {
      for (const float v : tensor.values) {
        const std::uint16_t bits = detail::float_to_bfloat16(v);
        std::memcpy(cursor, &bits, sizeof bits);  // little-endian hosts only, as the F32 path
        cursor += sizeof bits;
      }
      continue;
    }
    std::memcpy(cursor, tensor.values.data(), tensor.values.size() * sizeof(float));
    cursor += tensor.values.size() * sizeof(float);
  }
  detail::write_file_bytes(path, out);
}

}  // namespace robustcap::io
