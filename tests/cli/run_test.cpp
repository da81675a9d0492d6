// End-to-end: `robustcap run` and `robustcap import-weights` on the authors' reference vectors, and
// every malformed-input case they reject (one line on stderr, exit code 2).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>

#include "robustcap/io/npy.h"
#include "robustcap/io/safetensors.h"

#include "cli_runner.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kReference = kData / "reference" / "w64";
const fs::path kBody = kData / "reference" / "smpl_synth.npz";

using testing::run_cli_split;
using testing::slurp;
using testing::TestDir;
using Result = testing::SplitResult;

class RunCommandCli : public ::testing::Test {
 protected:
  Result cli(const std::string& args) { return run_cli_split(args, dir_); }
  // The sensor file of a reference sequence (architecture.md contract), optionally edited.
  fs::path sensors(const std::string& sequence, const std::function<void(io::NpzFile&)>& edit = {}) {
    const io::NpzFile ref = io::read_npz(kReference / (sequence + ".npz"));
    io::NpzFile s;
    s.set("imu_ori", ref.at("oric"));
    s.set("imu_acc", ref.at("accc"));
    s.set("kp2d", ref.at("j2dc"));
    s.set("gravity", ref.at("gravityc"));
    s.set("fps", io::NpyArray::scalar_f64(60.0));
    if (ref.at("has_first_tran").to_i64()[0]) {
      const auto ft = ref.at("first_tran").to_f32();
      s.set("first_tran", io::NpyArray::from_f32({3}, std::span<const float>(ft.data(), 3)));
    }
    s.set("first_frame", io::NpyArray::scalar_bool(ref.at("first_frame").to_i64()[0] != 0));
    if (edit) edit(s);
    const fs::path p = dir_ / (sequence + "_sensors.npz");
    io::write_npz(p, s);
    return p;
  }
  // Replaces one float of an f32 array.
  static void poke(io::NpzFile& s, const std::string& key, std::size_t index, float value) {
    auto v = s.at(key).to_f32();
    v[index] = value;
    s.set(key, io::NpyArray::from_f32(s.at(key).shape, v));
  }
  void expect_error(const Result& r, const std::string& needle) {
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "not one line: " << r.err;
  }
  std::string run_args(const fs::path& sensors_file, const fs::path& result = {}) {
    return "run " + sensors_file.string() + " --weights " + (kReference / "weights.pt").string() + " --body " +
           kBody.string() + " -o " + (result.empty() ? dir_ / "result.npz" : result).string();
  }
  // Worst difference of the result's pose and tran from the reference outputs.
  std::pair<double, double> compare_result(const std::string& sequence) {
    const io::NpzFile ref = io::read_npz(kReference / (sequence + ".npz"));
    const io::NpzFile got = io::read_npz(dir_ / "result.npz");
    double pose = 0, tran = 0;
    const auto rp = ref.at("pose").to_f32(), gp = got.at_shape("pose", {-1, 24, 3, 3}).to_f32();
    const auto rt = ref.at("tran").to_f32(), gt = got.at_shape("tran", {-1, 3}).to_f32();
    EXPECT_EQ(rp.size(), gp.size());
    for (std::size_t i = 0; i < rp.size() && i < gp.size(); ++i) pose = std::max(pose, double(std::abs(rp[i] - gp[i])));
    for (std::size_t i = 0; i < rt.size() && i < gt.size(); ++i) tran = std::max(tran, double(std::abs(rt[i] - gt[i])));
    const auto rc = ref.at("contact").to_f32(), gc = got.at_shape("contact", {-1, 2}).to_f32();
    for (std::size_t i = 0; i < rc.size(); ++i) EXPECT_NEAR(rc[i], gc[i], 1e-5);
    const auto rconf = ref.at("c").to_f64();
    const auto gconf = got.at_shape("confidence", {-1}).to_f32();
    for (std::size_t i = 0; i < rconf.size(); ++i) EXPECT_NEAR(rconf[i], gconf[i], 1e-6);
    return {pose, tran};
  }
  TestDir dir_{"robustcap_cli_run"};
};

TEST_F(RunCommandCli, RunReproducesReferenceOnEverySequence) {
  for (const char* seq : {"seq_a_first_frame", "seq_b_first_tran", "seq_c_long_occlusion", "seq_d_first_frame_occluded"}) {
    const Result r = cli(run_args(sensors(seq)));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("frames"), std::string::npos);
    const auto [pose, tran] = compare_result(seq);
    std::printf("[cli worst %s] pose=%.1e tran=%.1e\n", seq, pose, tran);
    EXPECT_LE(pose, 1e-5) << seq;
    EXPECT_LE(tran, 1e-4) << seq;
  }
}

// --precision: fp32 is the default (same bytes), bf16 and int8 change the output a little (the
// reference sequences' random weights), int8 more than bf16, and an unknown precision is refused.
TEST_F(RunCommandCli, PrecisionSelectsTheWeightsArithmetic) {
  const fs::path s = sensors("seq_c_long_occlusion");
  std::map<std::string, std::vector<float>> pose;
  for (const std::string p : {"", "fp32", "bf16", "int8"}) {
    const fs::path out = dir_ / ("result_" + (p.empty() ? std::string("default") : p) + ".npz");
    const Result r = cli(run_args(s, out) + (p.empty() ? "" : " --precision " + p));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    pose[p] = io::read_npz(out).at("pose").to_f32();
  }
  EXPECT_EQ(pose[""], pose["fp32"]);
  const auto worst = [&](const std::string& p) {
    double d = 0;
    for (std::size_t i = 0; i < pose[""].size(); ++i) d = std::max(d, double(std::abs(pose[""][i] - pose[p][i])));
    return d;
  };
  EXPECT_GT(worst("bf16"), 0.0);
  EXPECT_LT(worst("bf16"), worst("int8"));
  EXPECT_LT(worst("int8"), 0.5);  // rotation-matrix entries: close, not unrelated
  const Result bad = cli(run_args(s) + " --precision int4");
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_NE(bad.err.find("int4"), std::string::npos) << bad.err;
}

// import-weights --precision bf16 stores the step matrices as BF16 (a smaller file) and marks it:
// the file runs as bf16 by default with the bits of `--precision bf16` on the checkpoint. At
// --precision fp32 it runs the fp32 kernels on its bf16-rounded weights, which differ from the bf16
// kernels only in rounding each product before adding it (the bf16 kernels fuse them): close to the
// bf16 run, and much closer to it than the checkpoint's fp32 run. int8 is refused (quantised at load
// only).
TEST_F(RunCommandCli, ImportWeightsInBf16RunsAsBf16) {
  const fs::path s = sensors("seq_a_first_frame");
  const fs::path pt = kReference / "weights.pt", f32 = dir_ / "w.safetensors", b16 = dir_ / "w_bf16.safetensors";
  ASSERT_EQ(cli("import-weights " + pt.string() + " -o " + f32.string()).exit_code, 0);
  const Result imp = cli("import-weights " + pt.string() + " -o " + b16.string() + " --precision bf16");
  ASSERT_EQ(imp.exit_code, 0) << imp.err;
  EXPECT_NE(imp.out.find("36 step matrices as BF16"), std::string::npos) << imp.out;
  EXPECT_LT(fs::file_size(b16), 0.6 * fs::file_size(f32));
  const auto run = [&](const fs::path& weights, const std::string& extra, const std::string& name) {
    const fs::path out = dir_ / name;
    const Result r = cli("run " + s.string() + " --weights " + weights.string() + " --body " + kBody.string() + " -o " +
                         out.string() + extra);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return out;
  };
  const fs::path reference_bf16 = run(pt, " --precision bf16", "a.npz");
  EXPECT_EQ(slurp(run(b16, "", "b.npz")), slurp(reference_bf16));
  const auto pose = [](const fs::path& file) { return io::read_npz(file).at("pose").to_f32(); };
  const auto worst = [](const std::vector<float>& a, const std::vector<float>& b) {
    double d = 0;
    for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, double(std::abs(a[i] - b[i])));
    return d;
  };
  const std::vector<float> bf16 = pose(reference_bf16);
  const double unfused = worst(pose(run(b16, " --precision fp32", "c.npz")), bf16);
  const double fp32 = worst(pose(run(pt, "", "d.npz")), bf16);
  std::printf("[bf16 file] worst pose entry against --precision bf16: at fp32 %.2e, the checkpoint at fp32 %.2e\n",
              unfused, fp32);
  EXPECT_GT(fp32, 0.0);
  EXPECT_LT(unfused, 1e-4);
  EXPECT_LT(unfused, 0.1 * fp32);
  const Result int8 = cli("import-weights " + pt.string() + " -o " + (dir_ / "x.safetensors").string() + " --precision int8");
  EXPECT_EQ(int8.exit_code, 2);
}

TEST_F(RunCommandCli, ImportWeightsThenRunFromSafetensorsIsIdentical) {
  const fs::path st = dir_ / "w64.safetensors";
  const Result imp = cli("import-weights " + (kReference / "weights.pt").string() + " -o " + st.string());
  ASSERT_EQ(imp.exit_code, 0) << imp.err;
  const io::SafetensorsFile f = io::read_safetensors(st);
  EXPECT_EQ(f.metadata.at("source"), "weights.pt");
  for (const char* n : {"rnn2", "rnn3", "rnn4", "rnn6", "rnn7", "rnn8"}) EXPECT_EQ(f.metadata.at(std::string("width_") + n), "64");
  // The authors' checkpoint is the paper's 60 fps and velocity scale 3, recorded for the loader.
  EXPECT_EQ(f.metadata.at("robustcap.fps"), "60");
  EXPECT_EQ(f.metadata.at("robustcap.velocity_scale"), "3");
  const fs::path s = sensors("seq_c_long_occlusion");
  const fs::path a = dir_ / "a.npz", b = dir_ / "b.npz";
  ASSERT_EQ(cli(run_args(s, a)).exit_code, 0);
  const Result rb = cli("run " + s.string() + " --weights " + st.string() + " --body " + kBody.string() + " -o " + b.string());
  ASSERT_EQ(rb.exit_code, 0) << rb.err;
  const auto pa = io::read_npz(a).at("tran").to_f32(), pb = io::read_npz(b).at("tran").to_f32();
  EXPECT_EQ(pa, pb);
}

TEST_F(RunCommandCli, ImportWeightsRejectsWrongArchitecture) {
  // tests/fixtures/make_bad_method_weights.py: rnn8 missing, rnn4 input 170, an extra rnn5 tensor.
  const Result r = cli("import-weights " + (kData / "fusion" / "bad_architecture.pt").string() + " -o " +
                       (dir_ / "x.safetensors").string());
  expect_error(r, "missing rnn8.linear1.weight");
  EXPECT_NE(r.err.find("rnn4.linear1.weight is [8,170], expected [8,171]"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("unexpected tensor rnn5.linear1.weight"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "x.safetensors"));
  // A wrong output extension is a usage error.
  expect_error(cli("import-weights " + (kReference / "weights.pt").string() + " -o " + (dir_ / "x.bin").string()),
               ".safetensors");
}

TEST_F(RunCommandCli, RunWithWrongArchitectureWeightsListsProblems) {
  io::SafetensorsFile f;
  f.tensors["rnn2.linear1.weight"] = io::Tensor{{8, 72}, std::vector<float>(8 * 72)};
  const fs::path w = dir_ / "bad.safetensors";
  io::write_safetensors(w, f.tensors);
  const Result r = cli("run " + sensors("seq_a_first_frame").string() + " --weights " + w.string() + " -o " +
                       (dir_ / "r.npz").string());
  expect_error(r, "missing rnn2.rnn.weight_hh_l0");
  EXPECT_NE(r.err.find("missing rnn8.linear2.bias"), std::string::npos) << r.err;
}

TEST_F(RunCommandCli, RunRefusesWeightsTrainedForAnotherFrameRate) {
  const fs::path st = dir_ / "w30.safetensors";
  ASSERT_EQ(cli("import-weights " + (kReference / "weights.pt").string() + " -o " + st.string()).exit_code, 0);
  io::SafetensorsFile f = io::read_safetensors(st);
  f.metadata["robustcap.fps"] = "30";
  io::write_safetensors(st, f.tensors, f.metadata);
  const Result r = cli("run " + sensors("seq_a_first_frame").string() + " --weights " + st.string() + " --body " +
                       kBody.string() + " -o " + (dir_ / "r.npz").string());
  expect_error(r, st.string() + ": metadata robustcap.fps is '30', expected 60");
  EXPECT_FALSE(fs::exists(dir_ / "r.npz"));
}

TEST_F(RunCommandCli, NoVisionRunsImuOnly) {
  const Result r = cli(run_args(sensors("seq_a_first_frame")) + " --no-vision --no-floor");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto conf = io::read_npz(dir_ / "result.npz").at("confidence").to_f32();
  for (float c : conf) ASSERT_EQ(c, 0.0f);
}

TEST_F(RunCommandCli, BvhOutputWritten) {
  const fs::path bvh = dir_ / "out.bvh";
  const Result r = cli(run_args(sensors("seq_b_first_tran")) + " --bvh " + bvh.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text = slurp(bvh);
  EXPECT_EQ(text.rfind("HIERARCHY", 0), 0u);
  EXPECT_NE(text.find("Frames: 240"), std::string::npos);
}

TEST_F(RunCommandCli, HelpExplainsEveryOption) {
  const Result r = cli("run --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* opt : {"--weights", "--body", "--output", "--bvh", "--reproj", "--live", "--no-floor", "--no-vision"})
    EXPECT_NE(r.out.find(opt), std::string::npos) << opt;
  EXPECT_NE(cli("import-weights --help").out.find("--output"), std::string::npos);
}

TEST_F(RunCommandCli, MissingArray) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) {
                 io::NpzFile t;
                 for (const auto& [k, v] : s.entries())
                   if (k != "imu_acc") t.set(k, v);
                 s = t;
               }))),
               "imu_acc");
}

TEST_F(RunCommandCli, WrongShape) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) {
                 s.set("imu_acc", io::NpyArray::from_f32({280, 5, 3}, std::vector<float>(280 * 15)));
               }))),
               "imu_acc");
}

TEST_F(RunCommandCli, WrongDtype) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) {
                 const auto v = s.at("kp2d").to_f64();
                 s.set("kp2d", io::NpyArray::from_f64(s.at("kp2d").shape, v));
               }))),
               "kp2d is <f8, expected <f4");
}

TEST_F(RunCommandCli, NaNAccelerationNamesFrame) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) { poke(s, "imu_acc", 7 * 18 + 4, NAN); }))),
               "imu_acc frame 7 imu 1");
}

TEST_F(RunCommandCli, NonRotationNamesFrame) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) { poke(s, "imu_ori", 12 * 54 + 5 * 9, 3.0f); }))),
               "imu_ori frame 12 imu 5: expected a rotation");
}

TEST_F(RunCommandCli, ConfidenceOutOfRange) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) { poke(s, "kp2d", 3 * 99 + 10 * 3 + 2, 1.5f); }))),
               "kp2d frame 3 landmark 10: expected a confidence in [0,1]");
}

TEST_F(RunCommandCli, WrongFrameRate) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) { s.set("fps", io::NpyArray::scalar_f64(30)); }))),
               "fps: expected 60");
}

TEST_F(RunCommandCli, NonUnitGravity) {
  expect_error(cli(run_args(sensors("seq_a_first_frame", [](io::NpzFile& s) {
                 const float g[3] = {0, 2, 0};
                 s.set("gravity", io::NpyArray::from_f32({3}, g));
               }))),
               "gravity");
}

TEST_F(RunCommandCli, UnknownWeightsExtension) {
  const fs::path w = dir_ / "weights.bin";
  std::ofstream(w) << "x";
  expect_error(cli("run " + sensors("seq_a_first_frame").string() + " --weights " + w.string() + " -o " +
                   (dir_ / "r.npz").string()),
               "weights.bin");
}

}  // namespace
}  // namespace robustcap
