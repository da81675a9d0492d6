// safetensors: a file from the hand-written Python writer in make_npy_fixtures.py reads back
// exactly (F32, F64, F16 incl. subnormals, BF16), robustcap's writer round-trips and is readable by
// an independent Python parser, and every malformed header is named.
#include "robustcap/io/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "io/byte_io.h"
#include "io_test_util.h"

namespace robustcap::io {
namespace {

using testing::data_path;
using testing::expect_error;
using testing::ScratchDir;

TEST(Safetensors, ReadsPythonWrittenFileExactly) {
  std::ifstream in(data_path("io/python.safetensors.json"));
  const auto expected = nlohmann::json::parse(in);
  const SafetensorsFile file = read_safetensors(data_path("io/python.safetensors"));
  ASSERT_EQ(file.tensors.size(), expected["tensors"].size());
  for (const auto& [name, want] : expected["tensors"].items()) {
    SCOPED_TRACE(name);
    ASSERT_TRUE(file.tensors.contains(name));
    const Tensor& t = file.tensors.at(name);
    EXPECT_EQ(t.shape, want["shape"].get<std::vector<std::int64_t>>());
    const auto values = want["values"].get<std::vector<double>>();
    ASSERT_EQ(t.values.size(), values.size());
    for (std::size_t i = 0; i < values.size(); ++i) EXPECT_EQ(t.values[i], static_cast<float>(values[i])) << i;
  }
  EXPECT_EQ(file.metadata, (expected["metadata"].get<std::map<std::string, std::string>>()));
}

TEST(Safetensors, HalfConversionCoversSpecialValues) {
  EXPECT_EQ(detail::half_to_float(0x3c00), 1.0f);
  EXPECT_EQ(detail::half_to_float(0xc000), -2.0f);
  EXPECT_EQ(detail::half_to_float(0x7bff), 65504.0f);
  EXPECT_EQ(detail::half_to_float(0x0001), 5.9604644775390625e-08f);  // smallest subnormal
  EXPECT_EQ(detail::half_to_float(0x03ff), 6.097555160522461e-05f);   // largest subnormal
  EXPECT_TRUE(std::signbit(detail::half_to_float(0x8000)));
  EXPECT_TRUE(std::isinf(detail::half_to_float(0x7c00)));
  EXPECT_TRUE(std::isnan(detail::half_to_float(0x7e00)));
  EXPECT_EQ(detail::bfloat16_to_float(0x3f80), 1.0f);
  EXPECT_EQ(detail::bfloat16_to_float(0xc0a0), -5.0f);
}

TensorMap sample_tensors() {
  TensorMap tensors;
  tensors["rnn2.linear1.weight"] = {{3, 2}, {1.0f, -2.5f, 3.25f, 1e-38f, -0.0f, 6.0f}};
  tensors["rnn2.linear1.bias"] = {{3}, {0.5f, 0.25f, -0.125f}};
  tensors["empty"] = {{0, 4}, {}};
  tensors["scalar"] = {{}, {42.0f}};
  return tensors;
}

TEST(Safetensors, RoundTripWithMetadata) {
  ScratchDir dir;
  const TensorMap tensors = sample_tensors();
  const std::map<std::string, std::string> metadata = {{"format", "pt"}, {"widths", "64"}};
  write_safetensors(dir / "w.safetensors", tensors, metadata);
  const SafetensorsFile back = read_safetensors(dir / "w.safetensors");
  EXPECT_EQ(back.metadata, metadata);
  ASSERT_EQ(back.tensors.size(), tensors.size());
  for (const auto& [name, t] : tensors) {
    SCOPED_TRACE(name);
    EXPECT_EQ(back.tensors.at(name).shape, t.shape);
    ASSERT_EQ(back.tensors.at(name).values.size(), t.values.size());
    // Bit for bit (memcmp, not ==: a NaN must come back as the same NaN); an empty tensor has no data pointer.
    if (!t.values.empty()) EXPECT_EQ(0, std::memcmp(back.tensors.at(name).values.data(), t.values.data(), t.values.size() * 4));
  }
  // The data buffer starts 8-byte aligned.
  const auto bytes = detail::read_file_bytes(dir / "w.safetensors");
  EXPECT_EQ(detail::load_le<std::uint64_t>(bytes.data()) % 8, 0u);
}

// Tensors named for BF16 are stored in 2 bytes each, rounded to nearest with ties to even (checked
// on values just above, at and below a tie), and read back as those rounded values; the others stay
// F32 bit for bit; naming a tensor that is not there is refused.
TEST(Safetensors, WritesChosenTensorsAsBf16) {
  ScratchDir dir;
  TensorMap tensors;
  // 1 + 2^-8 is a tie between 1 and 1 + 2^-7 (ties to the even 1); 1 + 3*2^-8 ties up to 1 + 2^-6.
  const float tie_down = 1.0f + std::ldexp(1.0f, -8), tie_up = 1.0f + 3 * std::ldexp(1.0f, -8);
  const float above = std::nextafter(tie_down, 2.0f);
  tensors["a"] = {{5}, {tie_down, tie_up, above, -3.0f, 0.1f}};
  tensors["b"] = {{2}, {0.1f, 1e-30f}};
  write_safetensors(dir / "w.safetensors", tensors, {}, {"a"});
  const SafetensorsFile back = read_safetensors(dir / "w.safetensors");
  const std::vector<float> expected_a = {1.0f, 1.0f + std::ldexp(1.0f, -6), 1.0f + std::ldexp(1.0f, -7), -3.0f,
                                         detail::bfloat16_to_float(0x3dcd)};
  EXPECT_EQ(back.tensors.at("a").values, expected_a);
  EXPECT_EQ(back.tensors.at("b").values, tensors["b"].values);
  // 8 header-length bytes, the header, 5 x 2 + 2 x 4 data bytes.
  EXPECT_EQ(std::filesystem::file_size(dir / "w.safetensors"), 8 + detail::load_le<std::uint64_t>(
                                                                       detail::read_file_bytes(dir / "w.safetensors").data()) + 18);
  const auto bytes = detail::read_file_bytes(dir / "w.safetensors");
  const std::string text(bytes.begin(), bytes.end());
  EXPECT_NE(text.find("\"a\":{\"dtype\":\"BF16\""), std::string::npos);
  EXPECT_NE(text.find("\"b\":{\"dtype\":\"F32\""), std::string::npos);
  EXPECT_THROW(write_safetensors(dir / "x.safetensors", tensors, {}, {"c"}), Error);
}

TEST(Safetensors, IndependentPythonParserReadsRobustcapOutput) {
  if (!testing::python_has("numpy")) GTEST_SKIP() << "no " << testing::python_interpreter() << " with numpy";
  ScratchDir dir;
  write_safetensors(dir / "w.safetensors", sample_tensors(), {{"format", "pt"}});
  const std::string script = R"PY(
import json, struct, sys
import numpy as np
raw = open(sys.argv[1], "rb").read()
n = struct.unpack("<Q", raw[:8])[0]
header = json.loads(raw[8:8 + n])
data = raw[8 + n:]
assert header.pop("__metadata__") == {"format": "pt"}
t = {k: np.frombuffer(data[v["data_offsets"][0]:v["data_offsets"][1]], "<f4").reshape(v["shape"])
     for k, v in header.items() if v["dtype"] == "F32"}
assert len(t) == 4
assert t["rnn2.linear1.weight"].tolist() == [[1.0, -2.5], [3.25, np.float32(1e-38)], [-0.0, 6.0]]
assert t["rnn2.linear1.bias"].tolist() == [0.5, 0.25, -0.125]
assert t["empty"].shape == (0, 4) and t["scalar"].shape == () and float(t["scalar"]) == 42.0
ends = sorted(v["data_offsets"] for v in header.values())
assert ends[-1][1] == len(data), "data buffer fully used"
print("ok")
)PY";
  std::string log;
  EXPECT_EQ(testing::run_python(dir, script, (dir / "w.safetensors").string(), log), 0) << log;
}

TEST(Safetensors, WriterRejectsInconsistentTensors) {
  ScratchDir dir;
  TensorMap bad;
  bad["w"] = {{2, 2}, {1.0f, 2.0f, 3.0f}};
  expect_error([&] { write_safetensors(dir / "bad.safetensors", bad); }, ErrorKind::kShape,
               {"tensor 'w' shape [2,2] needs 4 values, got 3"});
}

// A file with this header text and `data_bytes` bytes of data.
std::vector<std::uint8_t> make_file(const std::string& header, std::size_t data_bytes) {
  std::vector<std::uint8_t> bytes(8);
  const std::uint64_t n = header.size();
  std::memcpy(bytes.data(), &n, 8);
  bytes.insert(bytes.end(), header.begin(), header.end());
  bytes.resize(bytes.size() + data_bytes, 0);
  return bytes;
}

TEST(SafetensorsMalformed, HeadersAreRejectedWithNamedErrors) {
  auto parse = [](const std::vector<std::uint8_t>& bytes) { return [bytes] { parse_safetensors(bytes, "w.st"); }; };
  expect_error(parse({1, 2, 3}), ErrorKind::kFormat, {"w.st: truncated: 3 bytes"});
  auto beyond = make_file("{}", 0);
  beyond[0] = 200;
  expect_error(parse(beyond), ErrorKind::kFormat, {"w.st: header length 200 is beyond the file (2 bytes"});
  expect_error(parse(make_file("{\"a\": ", 0)), ErrorKind::kFormat, {"w.st: header is not valid JSON"});
  expect_error(parse(make_file("[1,2]", 0)), ErrorKind::kFormat, {"w.st: header is not a JSON object"});
  expect_error(parse(make_file(R"({"a":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})", 8)), ErrorKind::kDtype,
               {"w.st: tensor 'a' has unsupported dtype 'I64' (expected F32, F16, BF16 or F64)"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", 8)), ErrorKind::kFormat,
               {"w.st: tensor 'a': data_offsets [0, 16] out of range (data buffer is 8 bytes)"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8,0]}})", 8)), ErrorKind::kFormat,
               {"end before begin"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8)), ErrorKind::kShape,
               {"w.st: tensor 'a': shape [3] of F32 needs 12 bytes, data_offsets span 8"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                               R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                               12)),
               ErrorKind::kFormat, {"w.st: tensors 'a' [0, 8) and 'b' [4, 12) overlap"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", 8)), ErrorKind::kFormat,
               {"negative dimension"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[2]}})", 8)), ErrorKind::kFormat,
               {"tensor 'a' lacks dtype, shape or data_offsets"});
  expect_error(parse(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0]}})", 8)), ErrorKind::kFormat,
               {"data_offsets is [0], expected [begin, end]"});
  expect_error(parse(make_file(R"({"__metadata__":{"n":3}})", 0)), ErrorKind::kFormat,
               {"__metadata__ entry 'n' is number, expected a string"});
  expect_error([&] { read_safetensors(data_path("io/missing.safetensors")); }, ErrorKind::kIo, {"cannot open"});
}

TEST(SafetensorsMalformed, TruncatedPythonFileIsOutOfRange) {
  auto bytes = detail::read_file_bytes(data_path("io/python.safetensors"));
  bytes.resize(bytes.size() - 4);
  expect_error([&] { parse_safetensors(bytes, "cut.st"); }, ErrorKind::kFormat, {"cut.st: tensor '", "out of range"});
}

}  // namespace
}  // namespace robustcap::io
