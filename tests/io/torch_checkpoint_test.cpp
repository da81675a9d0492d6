// torch.save reader: fixtures from tests/fixtures/make_torch_fixtures.py (torch 1.13) compare
// exactly with NumPy sidecars, the authors' weights.pt equals weights.npz, and broken files are named.
#include "robustcap/io/torch_checkpoint.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "io/pickle.h"
#include "io_test_util.h"
#include "robustcap/io/npy.h"

namespace robustcap::io {
namespace {

using testing::data_path;
using testing::expect_error;

std::filesystem::path torch_path(const std::string& name) { return data_path("io/torch/" + name); }

void expect_tensor_equals(const TorchTensor& t, const NpyArray& expected, const std::string& what) {
  SCOPED_TRACE(what);
  EXPECT_EQ(t.shape, expected.shape);
  ASSERT_EQ(static_cast<std::size_t>(t.numel()), expected.size());
  if (expected.dtype == DType::kF8) {
    const auto got = t.to_f64();
    const auto want = expected.to_f64();
    ASSERT_EQ(got.size(), want.size());
    for (std::size_t i = 0; i < want.size(); ++i) EXPECT_EQ(got[i], want[i]) << "element " << i;
  } else {
    EXPECT_EQ(t.to_i64(), expected.to_i64());
  }
}

TEST(TorchCheckpoint, StateDictOfMixedDtypes) {
  const PyObjectPtr root = read_torch_file(torch_path("state_dict.pt"));
  const NpzFile expected = read_npz(torch_path("state_dict.npz"));
  ASSERT_NE(root->as_dict(), nullptr);
  const auto& items = root->as_dict()->items;
  ASSERT_EQ(items.size(), expected.entries().size());
  for (std::size_t i = 0; i < items.size(); ++i) {
    // OrderedDict insertion order is kept.
    EXPECT_EQ(*items[i].first->as_string(), expected.entries()[i].first);
    ASSERT_NE(items[i].second->as_tensor(), nullptr);
    expect_tensor_equals(*items[i].second->as_tensor(), expected.entries()[i].second, expected.entries()[i].first);
    EXPECT_EQ(items[i].second->as_tensor()->device, "cpu");
  }
  const std::pair<const char*, TorchDType> dtypes[] = {
      {"f32", TorchDType::kFloat32}, {"f64", TorchDType::kFloat64}, {"f16", TorchDType::kFloat16},
      {"bf16", TorchDType::kBFloat16}, {"i64", TorchDType::kInt64}, {"i32", TorchDType::kInt32},
      {"i16", TorchDType::kInt16}, {"i8", TorchDType::kInt8}, {"u8", TorchDType::kUInt8}, {"bool", TorchDType::kBool}};
  for (const auto& [key, dtype] : dtypes) EXPECT_EQ(root->get(key)->as_tensor()->dtype, dtype) << key;
  EXPECT_TRUE(root->get("scalar")->as_tensor()->shape.empty());
  EXPECT_EQ(root->get("scalar")->as_tensor()->to_f32(), std::vector<float>{2.5f});
  EXPECT_EQ(root->get("f16")->as_tensor()->to_f32()[0], 5.9604644775390625e-08f);  // the subnormal half
  expect_error([&] { root->get("f32")->as_tensor()->to_i64(); }, ErrorKind::kDtype, {"floating-point"});
}

TEST(TorchCheckpoint, StateDictFlattensToFloatTensors) {
  const TensorMap tensors = read_torch_state_dict(torch_path("state_dict.pt"));
  const NpzFile expected = read_npz(torch_path("state_dict.npz"));
  ASSERT_EQ(tensors.size(), expected.entries().size());
  for (const auto& [key, array] : expected.entries()) {
    SCOPED_TRACE(key);
    const Tensor& t = tensors.at(key);
    EXPECT_EQ(t.shape, array.shape);
    const auto want = array.to_f64();
    ASSERT_EQ(t.values.size(), want.size());
    for (std::size_t i = 0; i < want.size(); ++i) EXPECT_EQ(t.values[i], static_cast<float>(want[i]));
  }
}

TEST(TorchCheckpoint, NestedDictOfListsLikeTheAuthorsDatasets) {
  const PyObjectPtr root = read_torch_file(torch_path("nested.pt"));
  const NpzFile expected = read_npz(torch_path("nested.npz"));
  for (const char* key : {"pose", "tran"}) {
    const PyList* list = root->get(key)->as_list();
    ASSERT_NE(list, nullptr) << key;
    ASSERT_EQ(list->size(), 2u);
    for (std::size_t i = 0; i < 2; ++i) {
      const std::string name = std::string(key) + std::to_string(i);
      expect_tensor_equals(*(*list)[i]->as_tensor(), expected.at(name), name);
    }
  }
  const PyList* names = root->get("name")->as_list();
  ASSERT_NE(names, nullptr);
  ASSERT_EQ(names->size(), 2u);
  EXPECT_EQ(*(*names)[0]->as_string(), "a");
  EXPECT_EQ(*(*names)[1]->as_string(), "b\u00fc");
  EXPECT_EQ(std::get<std::int64_t>(root->get("fps")->value), 60);
  EXPECT_EQ(std::get<std::int64_t>(root->get("big")->value), std::int64_t{1} << 40);
  EXPECT_EQ(std::get<std::int64_t>(root->get("neg")->value), -5);
  EXPECT_EQ(std::get<double>(root->get("scale")->value), 0.5);
  EXPECT_EQ(std::get<bool>(root->get("flag")->value), true);
  EXPECT_TRUE(root->get("none")->is_none());
  const PyTuple* pair = root->get("pair")->as_tuple();
  ASSERT_NE(pair, nullptr);
  ASSERT_EQ(pair->items.size(), 2u);
  EXPECT_EQ(std::get<std::int64_t>(pair->items[0]->value), 1);
  EXPECT_EQ(*pair->items[1]->as_string(), "x");
  // The int key 7 is kept (get() looks up string keys only).
  const auto& last = root->as_dict()->items.back();
  EXPECT_EQ(std::get<std::int64_t>(last.first->value), 7);
  EXPECT_EQ(*last.second->as_string(), "int key");
  EXPECT_EQ(root->get("absent"), nullptr);
  expect_error([&] { read_torch_state_dict(torch_path("nested.pt")); }, ErrorKind::kFormat,
               {"nested.pt: state dict entry 'pose' is a list, expected a tensor"});
}

TEST(TorchCheckpoint, ViewsWithStridesAndOffsetsShareOneStorage) {
  const PyObjectPtr root = read_torch_file(torch_path("views.pt"));
  const NpzFile expected = read_npz(torch_path("views.npz"));
  for (const auto& [key, array] : expected.entries()) {
    ASSERT_NE(root->get(key), nullptr) << key;
    expect_tensor_equals(*root->get(key)->as_tensor(), array, key);
  }
  // Independent of the sidecar: base = arange(24).reshape(4, 6), so transposed(i, j) = 6j + i.
  const auto t = root->get("transposed")->as_tensor()->to_f32();
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 4; ++j) EXPECT_EQ(t[i * 4 + j], static_cast<float>(6 * j + i));
  EXPECT_EQ(root->get("offset")->as_tensor()->to_f32(), (std::vector<float>{5, 6, 7, 8, 9, 10}));
  EXPECT_EQ(root->get("element")->as_tensor()->to_f32(), std::vector<float>{22.0f});
}

TEST(TorchCheckpoint, ParametersRebuildToTheirData) {
  const TensorMap tensors = read_torch_state_dict(torch_path("params.pt"));
  const NpzFile expected = read_npz(torch_path("params.npz"));
  ASSERT_EQ(tensors.size(), 2u);
  for (const auto& [key, array] : expected.entries()) {
    const auto want = array.to_f32();
    EXPECT_EQ(tensors.at(key).values, want) << key;
    EXPECT_EQ(tensors.at(key).shape, array.shape) << key;
  }
}

TEST(TorchCheckpoint, CudaStoragesLoadOnTheCpu) {
  const PyObjectPtr root = read_torch_file(torch_path("cuda.pt"));
  const NpzFile expected = read_npz(torch_path("cuda.npz"));
  for (const auto& [key, array] : expected.entries()) {
    const TorchTensor* t = root->get(key)->as_tensor();
    ASSERT_NE(t, nullptr) << key;
    EXPECT_EQ(t->device, "cuda:0");
    expect_tensor_equals(*t, array, key);
  }
}

TEST(TorchCheckpoint, AuthorsWeightsEqualTheirNpzExport) {
  const TensorMap pt = read_torch_state_dict(data_path("reference/w64/weights.pt"));
  const NpzFile npz = read_npz(data_path("reference/w64/weights.npz"));
  ASSERT_EQ(pt.size(), npz.entries().size());
  EXPECT_EQ(pt.size(), 78u);
  for (const auto& [key, array] : npz.entries()) {
    SCOPED_TRACE(key);
    ASSERT_TRUE(pt.contains(key));
    const Tensor& t = pt.at(key);
    EXPECT_EQ(t.shape, array.shape);
    const auto want = array.to_f32();
    ASSERT_EQ(t.values.size(), want.size());
    EXPECT_EQ(0, std::memcmp(t.values.data(), want.data(), want.size() * sizeof(float)));
  }
  EXPECT_EQ(pt.at("rnn2.rnn.weight_hh_l0").shape, (std::vector<std::int64_t>{256, 64}));
}

TEST(TorchCheckpointMalformed, BrokenFilesAreNamed) {
  const std::string truncated = torch_path("broken_truncated.pt").string();
  expect_error([&] { read_torch_file(truncated); }, ErrorKind::kFormat, {truncated + ": corrupt or truncated zip"});
  const std::string unknown = torch_path("broken_unknown_global.pt").string();
  expect_error([&] { read_torch_file(unknown); }, ErrorKind::kUnsupported,
               {unknown + ": unsupported global 'collections.Counter'", "at offset", "opcode 'c'"});
  const std::string legacy = torch_path("broken_legacy.pt").string();
  expect_error([&] { read_torch_file(legacy); }, ErrorKind::kUnsupported, {legacy + ": legacy (pre-1.6, non-zip)"});
  const std::string pickle = torch_path("broken_pickle.pt").string();
  expect_error([&] { read_torch_file(pickle); }, ErrorKind::kFormat, {pickle + ": params/data.pkl: truncated pickle", "offset"});
  const std::string missing = torch_path("broken_missing_storage.pt").string();
  expect_error([&] { read_torch_file(missing); }, ErrorKind::kMissing, {missing + ": storage entry 'params/data/0' is missing"});
  const std::string short_storage = torch_path("broken_short_storage.pt").string();
  expect_error([&] { read_torch_file(short_storage); }, ErrorKind::kFormat,
               {short_storage + ": params/data/0 is 8 bytes, expected 24 for 6 elements of torch.FloatStorage"});
  const std::string device = torch_path("broken_device.pt").string();
  expect_error([&] { read_torch_file(device); }, ErrorKind::kUnsupported,
               {device + ": storage 0 is on device 'xla' (expected cpu or cuda:N)", "opcode 'Q'"});
  expect_error([&] { read_torch_file(data_path("io/all_dtypes.npz")); }, ErrorKind::kFormat,
               {"all_dtypes.npz: no <archive>/data.pkl entry"});
  expect_error([&] { read_torch_file(data_path("io/f4_v1.npy")); }, ErrorKind::kFormat, {"not a torch.save zip"});
  expect_error([&] { read_torch_file(torch_path("absent.pt")); }, ErrorKind::kIo, {"absent.pt: cannot open"});
}

// --- the pickle machine on hand-assembled programs -----------------------------------------

detail::PickleHooks plain_hooks() {
  detail::PickleHooks hooks;
  hooks.find_class = [](const std::string& m, const std::string& n) -> detail::PickleRef {
    throw Error(ErrorKind::kUnsupported, "t.pkl: unsupported global '" + m + "." + n + "'");
  };
  hooks.persistent_load = [](const detail::PickleRef&) -> detail::PickleRef {
    throw Error(ErrorKind::kUnsupported, "no persistent ids");
  };
  hooks.call = [](const detail::PickleRef&, const detail::PickleRef&) -> detail::PickleRef {
    throw Error(ErrorKind::kUnsupported, "no calls");
  };
  return hooks;
}

detail::PickleRef run(const std::string& program) {
  const auto* p = reinterpret_cast<const std::uint8_t*>(program.data());
  return detail::unpickle(std::span(p, program.size()), "t.pkl", plain_hooks());
}

TEST(Pickle, ProtocolFourOpcodesAndMemo) {
  using namespace std::string_literals;
  // PROTO 4, FRAME, EMPTY_LIST, MEMOIZE, MARK, SHORT_BINUNICODE 'ab', BINFLOAT 1.5, LONG1 -2 (0xfe),
  // NEWTRUE, APPENDS, BINGET 0 (the list itself is memo 0), POP, STOP.
  const std::string program = "\x80\x04\x95\x00\x00\x00\x00\x00\x00\x00\x00"s + "]\x94(\x8c\x02"s + "ab"s +
                              "G\x3f\xf8\x00\x00\x00\x00\x00\x00"s + "\x8a\x01\xfe"s + "\x88"s + "e"s + "h\x00"s + "0"s + "."s;
  const auto root = run(program);
  ASSERT_EQ(root->kind, detail::PickleNode::Kind::kList);
  ASSERT_EQ(root->items.size(), 4u);
  EXPECT_EQ(root->items[0]->text, "ab");
  EXPECT_EQ(root->items[1]->real, 1.5);
  EXPECT_EQ(root->items[2]->integer, -2);
  EXPECT_TRUE(root->items[3]->flag);
}

TEST(Pickle, MalformedProgramsNameOpcodeAndOffset) {
  using namespace std::string_literals;
  expect_error([] { run("\x80\x02]"s); }, ErrorKind::kFormat, {"t.pkl: truncated pickle: no STOP", "offset 3"});
  expect_error([] { run("\x80\x02X\xff\x00\x00\x00"s + "ab."s); }, ErrorKind::kFormat, {"needs 255 bytes", "opcode 'X'"});
  expect_error([] { run("\x80\x02h\x05."s); }, ErrorKind::kFormat, {"memo key 5 was never stored", "offset 2"});
  expect_error([] { run("\x80\x02t."s); }, ErrorKind::kFormat, {"no MARK"});
  expect_error([] { run("\x80\x02\x85."s); }, ErrorKind::kFormat, {"stack underflow", "opcode 0x85"});
  expect_error([] { run("\x80\x02K\x03K\x01K\x02s."s); }, ErrorKind::kFormat, {"SETITEM(S) on a int"});
  expect_error([] { run("\x80\x02\xff."s); }, ErrorKind::kUnsupported, {"unsupported pickle opcode", "opcode 0xff"});
  expect_error([] { run("\x80\x02" "cos\nsystem\n."s); }, ErrorKind::kUnsupported,
               {"unsupported global 'os.system'", "at offset 2"});
  expect_error([] { run("\x80\x09."s); }, ErrorKind::kUnsupported, {"pickle protocol 9"});
}

}  // namespace
}  // namespace robustcap::io
