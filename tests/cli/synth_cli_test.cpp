// `robustcap synth` and `robustcap dataset build` end to end: the files they write follow their
// contracts, the seed reproduces them, bad input gives one error line and exit code 2.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "robustcap/io/npy.h"

#include "cli_runner.h"

namespace {

namespace fs = std::filesystem;

using robustcap::testing::contains;
using robustcap::testing::run_cli;
using robustcap::testing::TestDir;
using Result = robustcap::testing::CliResult;

int lines(const std::string& text) {
  int n = 0;
  for (char c : text) n += c == '\n';
  return n;
}

class SynthCliTest : public ::testing::Test {
 protected:
  std::string path(const std::string& name) const { return "\"" + (dir_ / name).string() + "\""; }
  TestDir dir_{"robustcap_synth_cli"};
};

TEST_F(SynthCliTest, HelpExplainsEveryOption) {
  const Result r = run_cli("synth --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* option : {"MOTION", "--output", "--procedural", "--frames", "--seed", "--camera", "--vision",
                             "--acc-smooth", "--confidence-bank", "--first-tran", "--body", "--fps"}) {
    EXPECT_TRUE(contains(r.output, option)) << option;
  }
  const Result d = run_cli("dataset build --help");
  EXPECT_EQ(d.exit_code, 0);
  for (const char* option : {"DIR", "--output", "--clip", "--clips-per-shard", "--seed", "--mirror", "--confidence-bank"}) {
    EXPECT_TRUE(contains(d.output, option)) << option;
  }
}

TEST_F(SynthCliTest, WritesTheSensorContractReproduciblyFromACmuClip) {
  const std::string bvh = "\"" + std::string(ROBUSTCAP_TEST_DATA_DIR) + "/synth/cmu/02_01.bvh\"";
  const Result a = run_cli("synth " + bvh + " -o " + path("a.npz") + " --seed 4 --vision heavy --first-tran -q");
  ASSERT_EQ(a.exit_code, 0) << a.output;
  const Result b = run_cli("synth " + bvh + " -o " + path("b.npz") + " --seed 4 --vision heavy --first-tran -q");
  ASSERT_EQ(b.exit_code, 0) << b.output;
  const robustcap::io::NpzFile na = robustcap::io::read_npz(dir_ / "a.npz");
  const robustcap::io::NpzFile nb = robustcap::io::read_npz(dir_ / "b.npz");
  const std::int64_t T = na.at("imu_ori").shape.at(0);
  EXPECT_EQ(T, 172);  // 343 frames at 120 Hz resampled to 60 fps
  EXPECT_NO_THROW(na.at_shape("imu_acc", {T, 6, 3}));
  EXPECT_NO_THROW(na.at_shape("kp2d", {T, 33, 3}));
  EXPECT_NO_THROW(na.at_shape("gt_pose", {T, 24, 3, 3}));
  EXPECT_NO_THROW(na.at_shape("gt_tran", {T, 3}));
  EXPECT_NO_THROW(na.at_shape("first_tran", {3}));
  EXPECT_EQ(na.at("first_frame").scalar(), 0.0);
  EXPECT_FALSE(na.at("episodes").to_strings().empty());
  for (const auto& [key, array] : na.entries()) {
    EXPECT_EQ(robustcap::io::serialize_npy(array), robustcap::io::serialize_npy(nb.at(key))) << key;
  }
  const Result c = run_cli("synth " + bvh + " -o " + path("c.npz") + " --seed 5 -q");
  ASSERT_EQ(c.exit_code, 0) << c.output;
  EXPECT_NE(robustcap::io::read_npz(dir_ / "c.npz").at("kp2d").data, na.at("kp2d").data);
}

TEST_F(SynthCliTest, FixedCameraFileAndProceduralWalk) {
  std::ofstream(dir_ / "cam.json") << R"({"K": [[1000,0,960],[0,1000,540],[0,0,1]], "image_size": [1920,1080],
    "R_cw": [[1,0,0],[0,-1,0],[0,0,-1]], "t_cw": [0, 0.9, 4]})";
  const Result r = run_cli("synth --procedural walk --frames 120 --camera " + path("cam.json") + " -o " + path("w.npz") +
                           " --vision occlude:left_arm:10-60,lost:80-90 --acc-smooth 4");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto npz = robustcap::io::read_npz(dir_ / "w.npz");
  EXPECT_NO_THROW(npz.at_shape("imu_ori", {120, 6, 3, 3}));
  const auto R = npz.f32("cam_R_cw", {3, 3});
  EXPECT_EQ(R[4], -1.0f);
  const auto g = npz.f32("gravity", {3});
  EXPECT_FLOAT_EQ(g[1], 1.0f);  // world down is camera +y for this camera
  const auto kp = npz.f32("kp2d", {120, 33, 3});
  for (int n = 0; n < 33; ++n) EXPECT_EQ(kp[(85 * 33 + n) * 3 + 2], 0.0f);  // lost
}

TEST_F(SynthCliTest, BadInputGivesOneLineAndExitCodeTwo) {
  const std::string out = " -o " + path("x.npz");
  for (const std::string& args : {
           "synth --procedural walk --vision fog:1-5" + out,
           "synth --procedural walk --vision dark:50-10" + out,
           "synth --procedural walk --frames 100 --vision dark:90-130" + out,
           "synth --procedural walk --vision medium" + out,
           "synth --procedural run" + out,
           "synth" + out,
           "synth " + path("missing.bvh") + out,
           "synth --procedural walk --camera " + path("missing.json") + out,
           "synth --procedural walk --acc-smooth 0" + out,
           "synth --procedural walk --confidence-bank " + path("missing.npy") + out,
       }) {
    const Result r = run_cli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
    EXPECT_EQ(lines(r.output), 1) << args << "\n" << r.output;
    EXPECT_TRUE(contains(r.output, "robustcap: error:")) << args << "\n" << r.output;
  }
  EXPECT_FALSE(fs::exists(dir_ / "x.npz"));
}

TEST_F(SynthCliTest, DatasetBuildWritesShardsWithProgress) {
  fs::create_directories(dir_ / "motions" / "sub");
  fs::copy_file(std::string(ROBUSTCAP_TEST_DATA_DIR) + "/synth/cmu/02_01.bvh", dir_ / "motions" / "sub" / "walk.bvh");
  std::ofstream(dir_ / "motions" / "broken.bvh") << "HIERARCHY\nROOT Hips\n";
  const Result r = run_cli("dataset build " + path("motions") + " -o " + path("shards") +
                           " --clip 60 --clips-per-shard 2 --seed 3 --mirror");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "100%")) << r.output;
  EXPECT_TRUE(contains(r.output, "ETA")) << r.output;
  EXPECT_TRUE(contains(r.output, "skipped")) << r.output;
  // 172 frames -> 170 after trimming -> clips of 60, 60, 50; twice with --mirror = 6 clips, 3 shards.
  ASSERT_TRUE(fs::exists(dir_ / "shards" / "shard_00002.npz")) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "shards" / "shard_00003.npz"));
  const auto shard = robustcap::io::read_npz(dir_ / "shards" / "shard_00001.npz");
  EXPECT_NO_THROW(shard.at_shape("kp2d_normalised", {2, 60, 33, 3}));
  EXPECT_EQ(shard.at("lengths").to_i64(), (std::vector<std::int64_t>{50, 60}));
  const Result empty = run_cli("dataset build " + path("nothing") + " -o " + path("s2"));
  EXPECT_EQ(empty.exit_code, 2) << empty.output;
  const Result bad_clip = run_cli("dataset build " + path("motions") + " -o " + path("s3") + " --clip 0");
  EXPECT_NE(bad_clip.exit_code, 0);
}

}  // namespace
