// End-to-end: `robustcap refine`, `run --refine` and `prior fit` on a synthesised walk, and every
// bad input they refuse (one line on stderr, exit code 2): a result of another length, a sensor
// file without the camera's K, a NaN in the result, a foreign prior file.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>

#include "robustcap/io/npy.h"

#include "cli_runner.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kPrior = kData / "refine" / "gmm.npz";

using testing::run_cli_split;
using testing::TestDir;
using Result = testing::SplitResult;

class RefineCli : public ::testing::Test {
 protected:
  // A 120-frame synthetic walk with its camera's K, and the online result of the bundled model.
  void SetUp() override {
    ASSERT_EQ(cli("synth --procedural walk --frames 120 --seed 3 --first-tran -q -o " + path("sensors.npz").string()).exit_code, 0);
    ASSERT_EQ(cli("run -q " + path("sensors.npz").string() + " -o " + path("online.npz").string()).exit_code, 0);
  }
  fs::path path(const std::string& name) const { return dir_ / name; }
  Result cli(const std::string& args) const { return run_cli_split(args, dir_); }
  static void expect_error(const Result& r, const std::string& needle) {
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "not one line: " << r.err;
  }
  // A copy of `from` with `edit` applied, written to `name`.
  template <typename Edit>
  fs::path edited(const fs::path& from, const std::string& name, Edit edit) const {
    io::NpzFile npz = io::read_npz(from);
    io::NpzFile out;
    for (const auto& [key, array] : npz.entries()) out.set(key, array);
    edit(out);
    io::write_npz(path(name), out);
    return path(name);
  }
  static std::vector<float> floats(const fs::path& file, const std::string& key) { return io::read_npz(file).at(key).to_f32(); }

  TestDir dir_{"refine_cli"};
};

TEST_F(RefineCli, RefinesAResultAndPrintsTheCostPerTerm) {
  const Result r = cli("refine " + path("sensors.npz").string() + " " + path("online.npz").string() + " -o " +
                       path("refined.npz").string() + " --prior " + kPrior.string() + " --bvh " + path("refined.bvh").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* term : {"reprojection", "pose_prior", "angle_prior", "consistency_3d", "imu", "smooth_2d", "smooth_3d", "total"})
    EXPECT_NE(r.out.find(term), std::string::npos) << term << "\n" << r.out;
  EXPECT_NE(r.out.find("px ->"), std::string::npos) << r.out;
  const auto online = floats(path("online.npz"), "pose"), refined = floats(path("refined.npz"), "pose");
  ASSERT_EQ(online.size(), refined.size());
  EXPECT_NE(online, refined);  // it moved
  // Confidence and contact are the online pass's.
  EXPECT_EQ(floats(path("online.npz"), "confidence"), floats(path("refined.npz"), "confidence"));
  EXPECT_TRUE(fs::file_size(path("refined.bvh")) > 0);
}

TEST_F(RefineCli, RunRefineEqualsRunThenRefine) {
  ASSERT_EQ(cli("refine -q " + path("sensors.npz").string() + " " + path("online.npz").string() + " -o " +
                path("two_step.npz").string() + " --prior " + kPrior.string())
                .exit_code,
            0);
  const Result r = cli("run " + path("sensors.npz").string() + " --refine --prior " + kPrior.string() + " -o " +
                       path("one_step.npz").string() + " --online " + path("one_step_online.npz").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("refined"), std::string::npos) << r.out;
  for (const char* key : {"pose", "tran"}) EXPECT_EQ(floats(path("one_step.npz"), key), floats(path("two_step.npz"), key)) << key;
  EXPECT_EQ(floats(path("one_step_online.npz"), "pose"), floats(path("online.npz"), "pose"));
}

TEST_F(RefineCli, WithoutKeypointsTheResultIsTheOnlineOne) {
  const fs::path blind = edited(path("sensors.npz"), "blind.npz", [](io::NpzFile& s) {
    auto kp = s.at("kp2d").to_f32();
    for (std::size_t i = 2; i < kp.size(); i += 3) kp[i] = 0.0f;
    s.set("kp2d", io::NpyArray::from_f32(s.at("kp2d").shape, kp));
  });
  ASSERT_EQ(cli("run -q " + blind.string() + " -o " + path("blind_online.npz").string()).exit_code, 0);
  ASSERT_EQ(cli("refine -q " + blind.string() + " " + path("blind_online.npz").string() + " -o " + path("blind_refined.npz").string() +
                " --prior " + kPrior.string())
                .exit_code,
            0);
  for (const char* key : {"pose", "tran"})
    EXPECT_EQ(floats(path("blind_online.npz"), key), floats(path("blind_refined.npz"), key)) << key;
}

TEST_F(RefineCli, AResultOfAnotherLengthIsRefused) {
  ASSERT_EQ(cli("synth --procedural walk --frames 90 --seed 3 -q -o " + path("short.npz").string()).exit_code, 0);
  expect_error(cli("refine " + path("short.npz").string() + " " + path("online.npz").string() + " -o " + path("x.npz").string() +
                   " --prior " + kPrior.string()),
               "has 90 frames");
  EXPECT_FALSE(fs::exists(path("x.npz")));
}

TEST_F(RefineCli, AMissingKIsRefusedUnlessGiven) {
  const fs::path no_k = edited(path("sensors.npz"), "no_k.npz", [](io::NpzFile& s) {
    io::NpzFile out;
    for (const auto& [key, array] : s.entries())
      if (key != "cam_K") out.set(key, array);
    s = out;
  });
  const std::string base = "refine " + no_k.string() + " " + path("online.npz").string() + " --prior " + kPrior.string();
  const Result r = cli(base + " -o " + path("no_k_out.npz").string());
  expect_error(r, "cam_K");
  EXPECT_NE(r.err.find("--K"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("no_k.npz"), std::string::npos) << r.err;
  const auto K = floats(path("sensors.npz"), "cam_K");
  const std::string k = std::to_string(K[0]) + "," + std::to_string(K[4]) + "," + std::to_string(K[2]) + "," + std::to_string(K[5]);
  EXPECT_EQ(cli(base + " -q -o " + path("with_k.npz").string() + " --K " + k).exit_code, 0);
  expect_error(cli(base + " -o " + path("bad_k.npz").string() + " --K 1000,1000,960"), "--K");
  // The same for run --refine: refused before the online pass writes anything.
  expect_error(cli("run " + no_k.string() + " --refine --prior " + kPrior.string() + " -o " + path("run_no_k.npz").string()), "cam_K");
  EXPECT_FALSE(fs::exists(path("run_no_k.npz")));
}

TEST_F(RefineCli, NonFiniteValuesAreRefusedByName) {
  const fs::path nan_result = edited(path("online.npz"), "nan_result.npz", [](io::NpzFile& s) {
    auto tran = s.at("tran").to_f32();
    tran[3 * 40 + 1] = std::numeric_limits<float>::quiet_NaN();
    s.set("tran", io::NpyArray::from_f32(s.at("tran").shape, tran));
  });
  const Result r = cli("refine " + path("sensors.npz").string() + " " + nan_result.string() + " -o " + path("y.npz").string() +
                       " --prior " + kPrior.string());
  expect_error(r, "nan_result.npz");
  EXPECT_NE(r.err.find("40"), std::string::npos) << r.err;
  const fs::path nan_k = edited(path("sensors.npz"), "nan_k.npz", [](io::NpzFile& s) {
    auto K = s.at("cam_K").to_f32();
    K[0] = std::numeric_limits<float>::quiet_NaN();
    s.set("cam_K", io::NpyArray::from_f32({3, 3}, K));
  });
  expect_error(cli("refine " + nan_k.string() + " " + path("online.npz").string() + " -o " + path("z.npz").string() + " --prior " +
                   kPrior.string()),
               "cam_K");
}

TEST_F(RefineCli, APriorThatIsNotOneIsRefusedByName) {
  expect_error(cli("refine " + path("sensors.npz").string() + " " + path("online.npz").string() + " -o " + path("w.npz").string() +
                   " --prior " + path("sensors.npz").string()),
               "sensors.npz");
}

TEST_F(RefineCli, PriorFitWritesAPriorThatRefineReads) {
  // The bundled CMU clips: a small but real fit.
  const Result r = cli("prior fit " + (fs::path(ROBUSTCAP_SOURCE_DIR) / "data" / "cmu").string() + " -o " +
                       path("fitted.npz").string() + " --components 2 --mirror --exclude '131_*'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const io::NpzFile prior = io::read_npz(path("fitted.npz"));
  EXPECT_EQ(prior.at("means").shape, (std::vector<std::int64_t>{2, 69}));
  EXPECT_EQ(prior.at("covars").shape, (std::vector<std::int64_t>{2, 69, 69}));
  EXPECT_NEAR(prior.at("weights").to_f64()[0] + prior.at("weights").to_f64()[1], 1.0, 1e-9);
  EXPECT_EQ(cli("refine -q " + path("sensors.npz").string() + " " + path("online.npz").string() + " -o " + path("v.npz").string() +
                " --prior " + path("fitted.npz").string())
                .exit_code,
            0);
  expect_error(cli("prior fit " + path("no_such_dir").string() + " -o " + path("u.npz").string()), "no_such_dir");
}

}  // namespace
}  // namespace robustcap
