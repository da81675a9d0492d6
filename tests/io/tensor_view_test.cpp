// Weight files read in place (tensor_view.h): the views of map_safetensors and map_torch_state_dict
// hold exactly the values the copying readers return (unaligned data, every dtype, strided and
// integer tensors, deflated zip entries included), stay valid after release(), and a corrupt
// storage is caught by its CRC-32 and named.
#include "robustcap/io/tensor_view.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <iterator>

#include "io_test_util.h"
#include "robustcap/io/npy.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::io {
namespace {

using testing::data_path;
using testing::expect_error;
using testing::ScratchDir;

std::vector<std::uint8_t> file_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

// Bit-exact equality of float vectors (NaN payloads and signed zeros included).
void expect_same_bits(const std::vector<float>& got, const std::vector<float>& want, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  EXPECT_EQ(0, want.empty() ? 0 : std::memcmp(got.data(), want.data(), want.size() * sizeof(float))) << what;
}

void expect_views_equal(const MappedTensors& views, const TensorMap& copies) {
  ASSERT_EQ(views.tensors.size(), copies.size());
  for (const auto& [name, t] : copies) {
    ASSERT_TRUE(views.tensors.contains(name)) << name;
    const TensorView& v = views.tensors.at(name);
    EXPECT_EQ(v.shape, t.shape) << name;
    expect_same_bits(v.to_f32(), t.values, name);
  }
}

TEST(TensorView, SafetensorsViewsAreTheFileBytesAndEqualTheCopies) {
  const auto path = data_path("io/python.safetensors");
  const MappedTensors views = map_safetensors(path);
  const SafetensorsFile copies = read_safetensors(path);
  expect_views_equal(views, copies.tensors);
  EXPECT_EQ(views.metadata, copies.metadata);
  EXPECT_EQ(views.tensors.at("half").dtype, ViewDType::kF16);
  EXPECT_EQ(views.tensors.at("bf16").dtype, ViewDType::kBF16);
  EXPECT_EQ(views.tensors.at("layer.bias64").dtype, ViewDType::kF64);
  for (const auto& [name, v] : views.tensors) EXPECT_NE(v.mapping, nullptr) << name << " is not in the mapped file";
  // A part of a tensor, converted.
  float two[2];
  views.tensors.at("half").to_f32(1, 2, two);
  EXPECT_EQ(two[0], copies.tensors.at("half").values[1]);
  EXPECT_EQ(two[1], copies.tensors.at("half").values[2]);
}

TEST(TensorView, UnalignedSafetensorsDataReadsTheSame) {
  // One more header byte (JSON allows trailing spaces) puts the data buffer at an odd address.
  const std::vector<std::uint8_t> original = file_bytes(data_path("io/python.safetensors"));
  std::uint64_t header_len = 0;
  std::memcpy(&header_len, original.data(), 8);
  std::vector<std::uint8_t> shifted(original.begin(), original.begin() + 8 + static_cast<std::ptrdiff_t>(header_len));
  shifted.push_back(' ');
  shifted.insert(shifted.end(), original.begin() + 8 + static_cast<std::ptrdiff_t>(header_len), original.end());
  ++header_len;
  std::memcpy(shifted.data(), &header_len, 8);
  ScratchDir dir;
  write_bytes(dir / "odd.safetensors", shifted);

  const MappedTensors views = map_safetensors(dir / "odd.safetensors");
  const auto address = reinterpret_cast<std::uintptr_t>(views.tensors.at("layer.weight").bytes.data());
  EXPECT_NE(address % alignof(float), 0u) << "the test needs float data at an unaligned address";
  expect_views_equal(views, read_safetensors(data_path("io/python.safetensors")).tensors);
}

TEST(TensorView, ReleasedBytesStayReadable) {
  const auto path = data_path("reference/w64/weights.pt");
  const MappedTensors views = map_torch_state_dict(path);
  for (const auto& [name, v] : views.tensors) {
    const std::vector<float> before = v.to_f32();
    v.release();
    expect_same_bits(v.to_f32(), before, name);
  }
}

TEST(TensorView, TorchStateDictInPlaceEqualsTheNpzExport) {
  const MappedTensors views = map_torch_state_dict(data_path("reference/w64/weights.pt"));
  const NpzFile npz = read_npz(data_path("reference/w64/weights.npz"));
  ASSERT_EQ(views.tensors.size(), npz.entries().size());
  for (const auto& [key, array] : npz.entries()) {
    ASSERT_TRUE(views.tensors.contains(key)) << key;
    const TensorView& v = views.tensors.at(key);
    EXPECT_EQ(v.shape, array.shape) << key;
    expect_same_bits(v.to_f32(), array.to_f32(), key);
    // torch.save stores its storages uncompressed: every weight is read where it lies.
    EXPECT_NE(v.mapping, nullptr) << key << " was copied";
    EXPECT_EQ(v.dtype, ViewDType::kF32) << key;
  }
}

TEST(TensorView, TorchMixedDtypesAndStridedViewsEqualTheObjectTree) {
  for (const char* file : {"state_dict.pt", "views.pt", "params.pt", "cuda.pt"}) {
    SCOPED_TRACE(file);
    const auto path = data_path(std::string("io/torch/") + file);
    const MappedTensors views = map_torch_state_dict(path);
    PyObjectPtr root = read_torch_file(path);
    if (PyObjectPtr nested = root->get("state_dict"); nested && nested->as_dict()) root = nested;
    ASSERT_NE(root->as_dict(), nullptr);
    ASSERT_EQ(views.tensors.size(), root->as_dict()->items.size());
    for (const auto& [key, value] : root->as_dict()->items) {
      const std::string& name = *key->as_string();
      ASSERT_TRUE(views.tensors.contains(name)) << name;
      EXPECT_EQ(views.tensors.at(name).shape, value->as_tensor()->shape) << name;
      expect_same_bits(views.tensors.at(name).to_f32(), value->as_tensor()->to_f32(), name);
    }
  }
}

TEST(TensorView, DeflatedTorchEntriesAreInflated) {
  if (!testing::python_has("zipfile")) GTEST_SKIP() << "no " << testing::python_interpreter();
  ScratchDir dir;
  std::string log;
  const std::string script = R"(import sys, zipfile
src, dst = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as b:
    for info in a.infolist():
        b.writestr(info.filename, a.read(info.filename))
)";
  const auto source = data_path("reference/w64/weights.pt");
  const auto deflated = dir / "deflated.pt";
  ASSERT_EQ(testing::run_python(dir, script, source.string() + " " + deflated.string(), log), 0) << log;
  const MappedTensors views = map_torch_state_dict(deflated);
  expect_views_equal(views, read_torch_state_dict(source));
  for (const auto& [name, v] : views.tensors) EXPECT_EQ(v.mapping, nullptr) << name << " cannot be in place";
}

TEST(TensorView, CorruptStorageIsCaughtByItsCrc) {
  // Flip a byte inside the first storage's data: the zip structure stays valid.
  std::vector<std::uint8_t> bytes = file_bytes(data_path("reference/w64/weights.pt"));
  const std::string entry = "weights/data/0";
  std::size_t header = 0;
  for (std::size_t i = 0; i + 30 + entry.size() <= bytes.size(); ++i) {
    if (bytes[i] == 'P' && bytes[i + 1] == 'K' && bytes[i + 2] == 3 && bytes[i + 3] == 4 &&
        std::memcmp(bytes.data() + i + 30, entry.data(), entry.size()) == 0) {
      header = i;
      break;
    }
  }
  const std::size_t data = header + 30 + (bytes[header + 26] | bytes[header + 27] << 8) + (bytes[header + 28] | bytes[header + 29] << 8);
  ASSERT_GT(data, 0u);
  bytes[data + 100] ^= 0x40;
  ScratchDir dir;
  const std::string path = (dir / "corrupt.pt").string();
  write_bytes(path, bytes);
  expect_error([&] { map_torch_state_dict(path); }, ErrorKind::kFormat,
               {path + ": weights/data/0: corrupt zip entry (CRC-32 "});
  expect_error([&] { read_torch_state_dict(path); }, ErrorKind::kFormat, {path + ": weights/data/0: corrupt zip entry"});
}

TEST(TensorView, MissingFilesAreNamed) {
  expect_error([] { map_safetensors(data_path("io/absent.safetensors")); }, ErrorKind::kIo,
               {"absent.safetensors: cannot open for reading"});
  expect_error([] { map_torch_state_dict(data_path("io/absent.pt")); }, ErrorKind::kIo, {"absent.pt: cannot open for reading"});
  expect_error([] { map_safetensors(data_path("io")); }, ErrorKind::kIo, {"not a regular file"});
  expect_error([] { map_torch_state_dict(data_path("io/torch/nested.pt")); }, ErrorKind::kFormat,
               {"nested.pt: state dict entry", "expected a tensor"});
}

TEST(TensorView, ViewsOfATensorMapBorrowItsValues) {
  TensorMap m;
  m["a"] = Tensor{{2, 2}, {1.0f, -2.0f, 3.5f, 0.0f}};
  const TensorViewMap views = view_tensors(m);
  EXPECT_TRUE(views.at("a").is_host_f32());
  EXPECT_EQ(views.at("a").bytes.data(), reinterpret_cast<const std::uint8_t*>(m["a"].values.data()));
  expect_same_bits(views.at("a").to_f32(), m["a"].values, "a");
  views.at("a").release();  // not mapped: nothing happens
  EXPECT_EQ(m["a"].values[2], 3.5f);
}

}  // namespace
}  // namespace robustcap::io
