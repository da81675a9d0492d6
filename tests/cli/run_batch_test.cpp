// `robustcap run DIR_OR_FILES... -o OUT_DIR`: the batch form writes one result per input, each the
// bytes of the single form's result for that file (any threads and batch), skips a bad file with one
// line naming it while the others are written (exit 2), and refuses inconsistent requests up front.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "robustcap/io/npy.h"

#include "cli_runner.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kReference = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64";

using testing::contains;
using testing::run_cli_split;
using testing::slurp;
using testing::TestDir;
using Result = testing::SplitResult;

class RunBatchCli : public ::testing::Test {
 protected:
  Result cli(const std::string& args) { return run_cli_split(args, dir_); }
  std::string weights() const { return " --weights " + (kReference / "weights.pt").string(); }
  // The sensor file of a reference sequence at `path`; `confidence_scale` moves it between regimes.
  static void write_sensors(const std::string& sequence, const fs::path& path, float confidence_scale = 1.0f,
                            bool bad_frame = false) {
    const io::NpzFile ref = io::read_npz(kReference / (sequence + ".npz"));
    io::NpzFile s;
    s.set("imu_ori", ref.at("oric"));
    s.set("imu_acc", ref.at("accc"));
    std::vector<float> kp = ref.at("j2dc").to_f32();
    for (std::size_t i = 2; i < kp.size(); i += 3) kp[i] *= confidence_scale;
    if (bad_frame) kp[(9 * 33 + 2) * 3 + 2] = 1.5f;  // frame 9: a confidence above 1
    s.set("kp2d", io::NpyArray::from_f32(ref.at("j2dc").shape, kp));
    s.set("gravity", ref.at("gravityc"));
    s.set("fps", io::NpyArray::scalar_f64(60.0));
    if (ref.at("has_first_tran").to_i64()[0]) {
      const auto ft = ref.at("first_tran").to_f32();
      s.set("first_tran", io::NpyArray::from_f32({3}, std::span<const float>(ft.data(), 3)));
    }
    s.set("first_frame", io::NpyArray::scalar_bool(ref.at("first_frame").to_i64()[0] != 0));
    fs::create_directories(path.parent_path());
    io::write_npz(path, s);
  }
  // in/: the four reference sequences (two in a subdirectory), one in the lerp band; extra/e.npz beside.
  void write_inputs() {
    write_sensors("seq_a_first_frame", in_ / "a.npz");
    write_sensors("seq_b_first_tran", in_ / "b.npz");
    write_sensors("seq_c_long_occlusion", in_ / "sub" / "c.npz");
    write_sensors("seq_d_first_frame_occluded", in_ / "sub" / "d.npz");
    write_sensors("seq_a_first_frame", dir_ / "extra" / "e.npz", 0.88f);
  }
  // The single form's result for `input`.
  std::string single(const fs::path& input) {
    const fs::path out = dir_ / "single.npz";
    const Result r = cli("run " + input.string() + weights() + " -q -o " + out.string());
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return slurp(out);
  }
  TestDir dir_{"robustcap_cli_run_batch"};
  fs::path in_ = dir_ / "in";
};

TEST_F(RunBatchCli, WritesOneResultPerInputEqualToTheSingleRun) {
  write_inputs();
  const std::vector<std::pair<fs::path, std::string>> expected = {
      {in_ / "a.npz", "a.npz"}, {in_ / "b.npz", "b.npz"}, {in_ / "sub" / "c.npz", "sub/c.npz"},
      {in_ / "sub" / "d.npz", "sub/d.npz"}, {dir_ / "extra" / "e.npz", "e.npz"}};
  for (const char* threads_batch : {"--threads 2 --batch 3", "--threads 1 --batch 16", ""}) {
    const fs::path out = dir_ / "out";
    fs::remove_all(out);
    const Result r = cli("run " + in_.string() + " " + (dir_ / "extra" / "e.npz").string() + weights() + " -o " +
                         out.string() + " " + threads_batch);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(contains(r.out, "run: 5 files, 1370 frames -> " + out.string())) << r.out;
    EXPECT_TRUE(contains(r.err, "5/5 files")) << r.err;  // the progress bar's last line
    for (const auto& [input, name] : expected) {
      const std::string got = slurp(out / name);
      ASSERT_FALSE(got.empty()) << name << " " << threads_batch;
      EXPECT_TRUE(got == single(input)) << name << " differs from the single run (" << threads_batch << ")";
    }
  }
}

TEST_F(RunBatchCli, ABadFileIsSkippedWithOneLineAndTheOthersAreWritten) {
  write_inputs();
  std::ofstream(in_ / "truncated.npz") << "PK not a zip";
  write_sensors("seq_b_first_tran", in_ / "sub" / "bad_frame.npz", 1.0f, true);
  const fs::path out = dir_ / "out";
  const Result r = cli("run " + in_.string() + weights() + " --threads 2 -o " + out.string());
  EXPECT_EQ(r.exit_code, 2) << r.err;
  std::vector<std::string> skipped;
  std::size_t at = 0;
  while ((at = r.err.find("run: skipped ", at)) != std::string::npos) {
    skipped.push_back(r.err.substr(at, r.err.find('\n', at) - at));
    ++at;
  }
  ASSERT_EQ(skipped.size(), 2u) << r.err;
  std::sort(skipped.begin(), skipped.end());
  EXPECT_TRUE(contains(skipped[0], (in_ / "sub" / "bad_frame.npz").string()) && contains(skipped[0], "frame 9")) << skipped[0];
  EXPECT_TRUE(contains(skipped[1], (in_ / "truncated.npz").string())) << skipped[1];
  EXPECT_TRUE(contains(r.err, "run: 2 of 6 files skipped")) << r.err;
  EXPECT_FALSE(fs::exists(out / "truncated.npz"));
  EXPECT_FALSE(fs::exists(out / "sub" / "bad_frame.npz"));
  for (const char* name : {"a.npz", "b.npz", "sub/c.npz", "sub/d.npz"}) {
    EXPECT_TRUE(slurp(out / name) == single(in_ / name)) << name;
  }
}

TEST_F(RunBatchCli, InconsistentRequestsAreRefusedUpFront) {
  write_inputs();
  const fs::path out = dir_ / "out";
  auto expect_usage = [&](const Result& r, const std::string& needle) {
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_TRUE(contains(r.err, needle)) << r.err;
    EXPECT_FALSE(fs::exists(out));
  };
  expect_usage(cli("run " + in_.string() + " " + (dir_ / "missing.npz").string() + weights() + " -o " + out.string()),
               "missing.npz");
  write_sensors("seq_a_first_frame", dir_ / "other" / "a.npz");
  expect_usage(cli("run " + (in_ / "a.npz").string() + " " + (dir_ / "other" / "a.npz").string() + weights() + " -o " +
                   out.string()),
               "both would write");
  expect_usage(cli("run " + in_.string() + weights() + " --refine -o " + out.string()), "take one input file");
  fs::create_directories(dir_ / "empty");
  expect_usage(cli("run " + (dir_ / "empty").string() + weights() + " -o " + out.string()), "found none");
  std::ofstream(dir_ / "file_out") << "x";
  const Result r = cli("run " + in_.string() + weights() + " -o " + (dir_ / "file_out").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.err, "expected a directory")) << r.err;
}

}  // namespace
}  // namespace robustcap
