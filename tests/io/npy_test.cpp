// .npy / .npz: fixtures written by NumPy (tests/fixtures/make_npy_fixtures.py) read back exactly,
// robustcap's own output reads back in robustcap and in NumPy, and every broken input is named.
#include "robustcap/io/npy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "io/byte_io.h"
#include "io_test_util.h"

namespace robustcap::io {
namespace {

using testing::data_path;
using testing::expect_error;
using testing::ScratchDir;

nlohmann::ordered_json load_sidecar() {
  std::ifstream in(data_path("io/all_dtypes.json"));
  return nlohmann::ordered_json::parse(in);
}

// Compares one array with its sidecar entry: descr, shape and every value exactly.
void expect_matches_sidecar(const std::string& key, const NpyArray& a, const nlohmann::ordered_json& expected) {
  SCOPED_TRACE(key);
  EXPECT_EQ(a.descr(), expected["descr"].get<std::string>());
  EXPECT_EQ(a.shape, expected["shape"].get<std::vector<std::int64_t>>());
  if (expected.contains("strings")) {
    EXPECT_EQ(a.to_strings(key), expected["strings"].get<std::vector<std::string>>());
    return;
  }
  ASSERT_TRUE(a.is_numeric());
  if (a.dtype == DType::kF4 || a.dtype == DType::kF8) {
    const auto want = expected["values"].get<std::vector<double>>();
    const auto got = a.to_f64(key);
    ASSERT_EQ(got.size(), want.size());
    for (std::size_t i = 0; i < want.size(); ++i) {
      EXPECT_EQ(got[i], want[i]) << "element " << i;
      EXPECT_EQ(std::signbit(got[i]), std::signbit(want[i])) << "element " << i;
    }
    if (a.dtype == DType::kF4) {
      const auto f = a.to_f32(key);
      for (std::size_t i = 0; i < want.size(); ++i) EXPECT_EQ(f[i], static_cast<float>(want[i]));
    }
  } else {
    EXPECT_EQ(a.to_i64(key), expected["values"].get<std::vector<std::int64_t>>());
  }
}

class SavezFixture : public ::testing::TestWithParam<const char*> {};

TEST_P(SavezFixture, EveryArrayMatchesNumpysValuesInFileOrder) {
  const auto sidecar = load_sidecar();
  const NpzFile npz = read_npz(data_path(std::string("io/") + GetParam()));
  ASSERT_EQ(npz.entries().size(), sidecar.size());
  std::size_t i = 0;
  for (const auto& [key, expected] : sidecar.items()) {
    EXPECT_EQ(npz.entries()[i].first, key);
    expect_matches_sidecar(key, npz.at(key), expected);
    ++i;
  }
}

INSTANTIATE_TEST_SUITE_P(StoredAndDeflate, SavezFixture,
                         ::testing::Values("all_dtypes.npz", "all_dtypes_compressed.npz"));

TEST(Npy, ZeroDimensionalArraysAreScalars) {
  const NpzFile npz = read_npz(data_path("io/all_dtypes.npz"));
  const NpyArray& gender = npz.at("gender");
  EXPECT_TRUE(gender.shape.empty());
  EXPECT_EQ(gender.size(), 1u);
  EXPECT_EQ(gender.descr(), "<U6");
  EXPECT_EQ(gender.to_strings(), std::vector<std::string>{"female"});
  EXPECT_EQ(npz.at("scalar_f8").scalar(), 3.25);
  EXPECT_EQ(npz.at("scalar_i8").scalar(), -7.0);
  expect_error([&] { npz.at("f4").scalar("f4"); }, ErrorKind::kShape, {"f4", "[3,4]"});
}

TEST(Npy, FortranOrderIsTransposedToCOrder) {
  // The fixture is np.asfortranarray(arange(24).reshape(2,3,4) * 0.5 - 3): element (i,j,k) of the
  // C-order result must be (12i + 4j + k) * 0.5 - 3 whatever the storage order on disk.
  const NpzFile npz = read_npz(data_path("io/all_dtypes_compressed.npz"));
  const NpyArray& a = npz.at("fortran");
  ASSERT_EQ(a.shape, (std::vector<std::int64_t>{2, 3, 4}));
  const auto v = a.to_f32();
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 4; ++k) EXPECT_EQ(v[i * 12 + j * 4 + k], (i * 12 + j * 4 + k) * 0.5f - 3.0f);
}

TEST(Npy, EmptyArrayHasNoData) {
  const NpzFile npz = read_npz(data_path("io/all_dtypes.npz"));
  const NpyArray& a = npz.at("empty");
  EXPECT_EQ(a.shape, (std::vector<std::int64_t>{0, 3}));
  EXPECT_EQ(a.size(), 0u);
  EXPECT_TRUE(a.data.empty());
  EXPECT_TRUE(a.to_f32().empty());
}

TEST(Npy, HeaderVersionsAndNativeByteOrderReadTheSame) {
  const NpyArray reference = read_npz(data_path("io/all_dtypes.npz")).at("f4");
  for (const char* name : {"io/f4_v1.npy", "io/f4_v2.npy", "io/f4_v3.npy", "io/f4_native_order.npy"}) {
    SCOPED_TRACE(name);
    const NpyArray a = read_npy(data_path(name));
    EXPECT_EQ(a.dtype, DType::kF4);
    EXPECT_EQ(a.shape, reference.shape);
    EXPECT_EQ(a.data, reference.data);
  }
}

TEST(Npz, Zip64EntriesRead) {
  const NpzFile npz = read_npz(data_path("io/zip64.npz"));
  EXPECT_EQ(npz.at("f4").data, read_npy(data_path("io/f4_v1.npy")).data);
}

void expect_same_arrays(const NpzFile& a, const NpzFile& b) {
  ASSERT_EQ(a.entries().size(), b.entries().size());
  for (std::size_t i = 0; i < a.entries().size(); ++i) {
    const auto& [key_a, x] = a.entries()[i];
    const auto& [key_b, y] = b.entries()[i];
    SCOPED_TRACE(key_a);
    EXPECT_EQ(key_a, key_b);
    EXPECT_EQ(x.dtype, y.dtype);
    EXPECT_EQ(x.shape, y.shape);
    EXPECT_EQ(x.item_size, y.item_size);
    EXPECT_EQ(x.data, y.data);
  }
}

TEST(Npz, RoundTripStoredAndDeflate) {
  ScratchDir dir;
  const NpzFile original = read_npz(data_path("io/all_dtypes.npz"));
  for (bool compress : {false, true}) {
    const auto path = dir / (compress ? "deflate.npz" : "stored.npz");
    write_npz(path, original, compress);
    expect_same_arrays(read_npz(path), original);
  }
  // Deflate must actually compress (u1 0..255 and zeros compress well): not just a renamed store.
  EXPECT_LT(std::filesystem::file_size(dir / "deflate.npz"), std::filesystem::file_size(dir / "stored.npz"));
}

TEST(Npz, EmptyArchiveRoundTrips) {
  ScratchDir dir;
  write_npz(dir / "empty.npz", NpzFile{});
  const NpzFile back = read_npz(dir / "empty.npz");
  EXPECT_TRUE(back.entries().empty());
  expect_error([&] { back.at("poses"); }, ErrorKind::kMissing, {"no array 'poses' (has: none)"});
}

TEST(Npz, AnEmptyOrTruncatedFileIsAnErrorNotAnEmptyArchive) {
  ScratchDir dir;
  { std::ofstream(dir / "zero.npz"); }
  expect_error([&] { read_npz(dir / "zero.npz"); }, ErrorKind::kFormat,
               {"zero.npz: expected a zip archive of at least 22 bytes, got 0 (an empty file)"});
  const std::uint8_t cut[10] = {'P', 'K', 5, 6};
  expect_error([&] { parse_npz(cut, "cut.npz"); }, ErrorKind::kFormat, {"cut.npz: expected a zip archive", "got 10 (truncated)"});
}

TEST(Npy, SerializeParseRoundTripIncludingVersion2Headers) {
  const std::vector<float> values = {1.5f, -2.0f, 0.0f, 3.25f, 1e-30f, -7.0f};
  const NpyArray a = NpyArray::from_f32({2, 3}, values);
  const auto bytes = serialize_npy(a);
  EXPECT_EQ(bytes[6], 1);
  // NumPy aligns the data to 64 bytes; we do too.
  EXPECT_EQ((bytes.size() - a.data.size()) % 64, 0u);
  const NpyArray back = parse_npy(bytes, "mem");
  EXPECT_EQ(back.to_f32(), values);

  // A header longer than 65535 bytes (many unit dimensions) needs format 2.0.
  NpyArray wide = NpyArray::scalar_f64(4.5);
  wide.shape.assign(30000, 1);
  const auto wide_bytes = serialize_npy(wide);
  EXPECT_EQ(wide_bytes[6], 2);
  const NpyArray wide_back = parse_npy(wide_bytes, "mem");
  EXPECT_EQ(wide_back.shape.size(), 30000u);
  EXPECT_EQ(wide_back.scalar(), 4.5);
}

TEST(Npy, ConstructorsAndConversions) {
  const std::int32_t i32[] = {-3, 0, 2147483647};
  EXPECT_EQ(NpyArray::from_i32({3}, i32).to_f64(), (std::vector<double>{-3, 0, 2147483647}));
  const bool flags[] = {true, false};
  EXPECT_EQ(NpyArray::from_bool({2}, flags).to_i64(), (std::vector<std::int64_t>{1, 0}));
  EXPECT_EQ(NpyArray::scalar_bool(true).scalar(), 1.0);
  const NpyArray s = NpyArray::from_string("jump \u00fc\u2603");
  EXPECT_EQ(s.descr(), "<U7");
  EXPECT_EQ(s.to_strings(), std::vector<std::string>{"jump \u00fc\u2603"});
  expect_error([&] { s.to_f32("name"); }, ErrorKind::kDtype, {"name", "expected a numeric array, got <U7"});
  const float f[] = {1.0f};
  expect_error([&] { NpyArray::from_f32({2, 2}, f); }, ErrorKind::kShape, {"[2,2]", "needs 4", "got 1"});
  expect_error([&] { NpyArray::from_f32({1}, f).to_i64("x"); }, ErrorKind::kDtype, {"x", "<f4"});
  expect_error([&] { NpyArray::from_string("\xff"); }, ErrorKind::kValue, {"invalid UTF-8"});
}

TEST(Npz, CheckedAccessNamesFileKeyAndShapes) {
  const NpzFile npz = read_npz(data_path("io/all_dtypes.npz"));
  const std::string file = data_path("io/all_dtypes.npz").string();
  EXPECT_EQ(npz.at_shape("f4", {-1, 4}).shape, (std::vector<std::int64_t>{3, 4}));
  EXPECT_EQ(npz.f32("f4", {3, 4}).size(), 12u);
  expect_error([&] { npz.at_shape("f4", {-1, 3}); }, ErrorKind::kShape, {file + ": f4 is [3,4], expected [*,3]"});
  expect_error([&] { npz.at_shape("f4", {12}); }, ErrorKind::kShape, {"f4 is [3,4], expected [12]"});
  expect_error([&] { npz.at("poses"); }, ErrorKind::kMissing,
               {file + ": no array 'poses' (has: f4, f8, i4, i8, u1, b1, gender, names,"});
  EXPECT_EQ(npz.find("poses"), nullptr);
  EXPECT_TRUE(npz.contains("gender"));
  expect_error([&] { npz.f32("names", {3}); }, ErrorKind::kDtype, {file + ": names", "<U7"});
}

TEST(Npz, SetReplacesKeepingOrder) {
  NpzFile npz("mem.npz");
  const float one[] = {1.0f};
  const float two[] = {2.0f};
  npz.set("a", NpyArray::from_f32({1}, one));
  npz.set("b", NpyArray::from_f32({1}, one));
  npz.set("a", NpyArray::from_f32({1}, two));
  ASSERT_EQ(npz.entries().size(), 2u);
  EXPECT_EQ(npz.entries()[0].first, "a");
  EXPECT_EQ(npz.at("a").scalar(), 2.0);
}

// --- malformed input: each names the file (and entry) and what was wrong -------------------

TEST(NpyMalformed, BrokenFixtures) {
  struct Case {
    const char* file;
    ErrorKind kind;
    std::vector<std::string> parts;
  };
  const std::vector<Case> cases = {
      {"io/broken_truncated.npy", ErrorKind::kFormat, {"data is 43 bytes, expected 48", "[3,4]"}},
      {"io/broken_preamble.npy", ErrorKind::kFormat, {"truncated"}},
      {"io/broken_magic.npy", ErrorKind::kFormat, {"bad magic"}},
      {"io/broken_header.npy", ErrorKind::kFormat, {"bad header dict"}},
      {"io/broken_dtype.npy", ErrorKind::kDtype, {"unsupported dtype '<c8'"}},
      {"io/broken_big_endian.npy", ErrorKind::kDtype, {"big-endian dtype '>f8'"}},
      {"io/broken_shape.npy", ErrorKind::kFormat, {"expected 60", "[3,5]"}},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.file);
    const std::string path = data_path(c.file).string();
    try {
      read_npy(data_path(c.file));
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), c.kind) << e.what();
      const std::string message = e.what();
      EXPECT_EQ(message.rfind(path + ": ", 0), 0u) << message;
      for (const auto& part : c.parts) EXPECT_NE(message.find(part), std::string::npos) << message;
    }
  }
}

TEST(NpyMalformed, InMemoryHeaders) {
  const NpyArray a = NpyArray::from_f32({2}, std::vector<float>{1.0f, 2.0f});
  const auto good = serialize_npy(a);
  const std::string header(good.begin() + 10, good.begin() + 10 + detail::load_le<std::uint16_t>(good.data() + 8));
  auto with_header = [&](std::string text) {
    text.resize(header.size(), ' ');
    std::vector<std::uint8_t> bytes(good.begin(), good.begin() + 10);
    bytes.insert(bytes.end(), text.begin(), text.end());
    bytes.insert(bytes.end(), good.begin() + 10 + static_cast<std::ptrdiff_t>(header.size()), good.end());
    return bytes;
  };
  expect_error([&] { parse_npy(with_header("{'descr': '<f4', 'shape': (2,), }"), "m.npy"); }, ErrorKind::kFormat,
               {"m.npy: bad header dict: expected keys descr, fortran_order and shape"});
  expect_error([&] { parse_npy(with_header("{'descr': '<f4', 'fortran_order': 0, 'shape': (2,), }"), "m.npy"); },
               ErrorKind::kFormat, {"m.npy: bad header dict"});
  expect_error([&] { parse_npy(with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (-2,), }"), "m.npy"); },
               ErrorKind::kFormat, {"m.npy: bad header dict", "non-negative"});
  expect_error([&] { parse_npy(with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), 'x': 1}"), "m.npy"); },
               ErrorKind::kFormat, {"m.npy: bad header dict"});
  expect_error([&] { parse_npy(with_header("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (2,)}"), "m.npy"); },
               ErrorKind::kDtype, {"m.npy: unsupported dtype: structured"});
  expect_error([&] { parse_npy(with_header("{'descr': '<f2', 'fortran_order': False, 'shape': (2,), }"), "m.npy"); },
               ErrorKind::kDtype, {"m.npy: unsupported dtype '<f2'"});
  expect_error([&] { parse_npy(with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2,)"), "m.npy"); },
               ErrorKind::kFormat, {"m.npy: bad header dict"});

  auto bumped = good;
  bumped[6] = 4;
  expect_error([&] { parse_npy(bumped, "m.npy"); }, ErrorKind::kUnsupported, {"m.npy: unsupported .npy version 4.0"});
  auto long_header = good;
  long_header[8] = 0xff;
  long_header[9] = 0xff;
  expect_error([&] { parse_npy(long_header, "m.npy"); }, ErrorKind::kFormat, {"m.npy: truncated: header is 65535 bytes"});
  expect_error([&] { parse_npy({}, "m.npy"); }, ErrorKind::kFormat, {"m.npy: truncated"});
}

// The other integer widths, as np.save writes them (SMPL conversions store faces as <u4).
TEST(Npy, OtherIntegerWidthsReadAsNumbers) {
  auto npy = [](const std::string& descr, std::vector<std::uint8_t> payload) {
    std::string header = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': (2,), }";
    header.resize(117, ' ');
    header += '\n';
    std::vector<std::uint8_t> bytes = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0,
                                       static_cast<std::uint8_t>(header.size()), 0};
    bytes.insert(bytes.end(), header.begin(), header.end());
    bytes.insert(bytes.end(), payload.begin(), payload.end());
    return bytes;
  };
  const NpyArray u4 = parse_npy(npy("<u4", {0xff, 0xff, 0xff, 0xff, 7, 0, 0, 0}), "f.npy");
  EXPECT_EQ(u4.descr(), "<u4");
  EXPECT_EQ(u4.to_i64(), (std::vector<std::int64_t>{4294967295LL, 7}));
  const NpyArray i2 = parse_npy(npy("<i2", {0xfe, 0xff, 3, 0}), "f.npy");
  EXPECT_EQ(i2.to_i64(), (std::vector<std::int64_t>{-2, 3}));
  const NpyArray u2 = parse_npy(npy("<u2", {0xfe, 0xff, 3, 0}), "f.npy");
  EXPECT_EQ(u2.to_f32(), (std::vector<float>{65534.0f, 3.0f}));
  const NpyArray i1 = parse_npy(npy("|i1", {0xff, 5}), "f.npy");
  EXPECT_EQ(i1.to_i64(), (std::vector<std::int64_t>{-1, 5}));
  expect_error([&] { parse_npy(npy("<u4", {1, 0, 0}), "f.npy"); }, ErrorKind::kFormat, {"f.npy"});
}

TEST(NpzMalformed, CorruptAndTruncatedArchivesAndMissingFiles) {
  const std::string corrupt = data_path("io/broken_corrupt.npz").string();
  expect_error([&] { read_npz(corrupt); }, ErrorKind::kFormat, {corrupt + ": f4.npy: corrupt zip entry"});
  const std::string truncated = data_path("io/broken_truncated.npz").string();
  expect_error([&] { read_npz(truncated); }, ErrorKind::kFormat, {truncated + ": corrupt or truncated zip archive"});
  expect_error([&] { read_npz(data_path("io/f4_v1.npy")); }, ErrorKind::kFormat, {"f4_v1.npy: corrupt or truncated zip"});
  expect_error([&] { read_npz(data_path("io/does_not_exist.npz")); }, ErrorKind::kIo, {"does_not_exist.npz: cannot open"});
}

TEST(NpzMalformed, BrokenEntryInsideArchiveNamesFileAndEntry) {
  ScratchDir dir;
  NpzFile npz;
  npz.set("trans", NpyArray::from_f32({2}, std::vector<float>{1.0f, 2.0f}));
  write_npz(dir / "ok.npz", npz, false);
  // Patch the stored entry's shape in place, (2,) -> (9,): the bytes no longer match the CRC.
  auto bytes = detail::read_file_bytes(dir / "ok.npz");
  const std::string needle = "'shape': (2,)";
  auto it = std::search(bytes.begin(), bytes.end(), needle.begin(), needle.end());
  ASSERT_NE(it, bytes.end());
  *(it + 10) = '9';
  // libzip verifies the CRC, so the patched archive must fail as a corrupt entry, naming it.
  expect_error([&] { parse_npz(bytes, "p.npz"); }, ErrorKind::kFormat, {"p.npz: trans.npy: corrupt zip entry"});
}

TEST(Npz, NumpyReadsRobustcapOutput) {
  if (!testing::python_has("numpy")) GTEST_SKIP() << "no " << testing::python_interpreter() << " with numpy";
  ScratchDir dir;
  NpzFile npz = read_npz(data_path("io/all_dtypes.npz"));
  const std::vector<float> made = {1.5f, -2.0f, 3.0f, 4.0f};
  npz.set("made_f32", NpyArray::from_f32({2, 2}, made));
  const std::string names[] = {"a", "\u00fc\u2603", ""};
  npz.set("made_strings", NpyArray::from_strings({3}, names));
  npz.set("made_gender", NpyArray::from_string("male"));
  npz.set("made_flag", NpyArray::scalar_bool(true));
  write_npz(dir / "stored.npz", npz, false);
  write_npz(dir / "deflate.npz", npz, true);
  write_npy(dir / "single.npy", npz.at("i8"));
  const std::string script = R"PY(
import sys
import numpy as np
ref = np.load(sys.argv[1])
single = np.load(sys.argv[4])
assert single.dtype == ref["i8"].dtype and np.array_equal(single, ref["i8"]), single
for path in sys.argv[2:4]:
    z = np.load(path)
    assert list(z.files)[:len(ref.files)] == list(ref.files), (path, z.files)
    for k in ref.files:
        assert z[k].dtype == ref[k].dtype, (path, k, z[k].dtype, ref[k].dtype)
        assert z[k].shape == ref[k].shape, (path, k)
        assert np.array_equal(z[k], ref[k]), (path, k)
    assert z["made_f32"].dtype == np.float32 and z["made_f32"].tolist() == [[1.5, -2.0], [3.0, 4.0]]
    assert z["made_strings"].tolist() == ["a", "\u00fc\u2603", ""], z["made_strings"]
    assert z["made_gender"].shape == () and str(z["made_gender"]) == "male"
    assert z["made_flag"].dtype == np.bool_ and bool(z["made_flag"])
print("ok")
)PY";
  std::string log;
  const int status = testing::run_python(dir, script,
                                         data_path("io/all_dtypes.npz").string() + " " + (dir / "stored.npz").string() +
                                             " " + (dir / "deflate.npz").string() + " " + (dir / "single.npy").string(),
                                         log);
  EXPECT_EQ(status, 0) << log;
  EXPECT_NE(log.find("ok"), std::string::npos) << log;
}

}  // namespace
}  // namespace robustcap::io
