// End-to-end: `robustcap eval` on committed fixtures whose metrics were computed independently in
// NumPy (tests/fixtures/make_eval_fixtures.py), batch pairing, the outputs (JSON, SVG, HTML), the
// HTML report in headless Chromium, and every malformed input (one line on stderr, exit code 2).
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_runner.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kEvalData = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "eval";

using testing::have_browser;
using testing::kNeedsBrowser;
using testing::run_cli_split;
using testing::run_command_split;
using testing::slurp;
using testing::TestDir;
using testing::web_check;
using Result = testing::SplitResult;

class EvalCli : public ::testing::Test {
 protected:
  Result run(const std::string& command) { return run_command_split(command, dir_); }
  Result cli(const std::string& args) { return run_cli_split("eval " + args, dir_); }
  static std::string data(const std::string& rel) { return (kEvalData / rel).string(); }

  // An error run: exit code 2, exactly one line on stderr, containing `needle`.
  void expect_error(const std::string& args, const std::string& needle) {
    const Result r = cli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << args << "\nstderr: " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }

  TestDir dir_{"robustcap_cli_eval"};
};

void expect_metrics_match(const nlohmann::json& got, const nlohmann::json& want, const std::string& name) {
  SCOPED_TRACE(name);
  EXPECT_EQ(got["frames"].get<int>(), want["frames"].get<int>());
  EXPECT_EQ(got["keypoints"].get<std::string>(), "smpl24");
  // Float32 inputs, double arithmetic on both sides: agreement to ~1e-6 relative.
  for (const char* key : {"mpjpe_m", "pa_mpjpe_m", "sip_error_deg", "angular_error_deg", "joint_position_error_cm",
                          "jitter_km_s3"}) {
    const double w = want[key].get<double>();
    EXPECT_NEAR(got[key].get<double>(), w, 1e-4 * std::abs(w) + 1e-7) << key;
  }
  for (const char* a : {"none", "first", "last"}) {
    const double w = want["translation_error_m"][a].get<double>();
    EXPECT_NEAR(got["translation_error_m"][a].get<double>(), w, 1e-6) << a;
  }
  EXPECT_TRUE(got["pve_m"].is_null());  // no mesh in the built-in body
}

TEST_F(EvalCli, SingleSequenceMatchesNumpy) {
  const nlohmann::json want = nlohmann::json::parse(slurp(kEvalData / "expected.json"));
  const fs::path json = dir_ / "out.json";
  const Result r = cli(data("results/walk_a.npz") + " --truth " + data("sensors/walk_a.npz") + " --json " + json.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("24 SMPL joints"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("walk_a"), std::string::npos);
  EXPECT_EQ(r.out.find("mean"), std::string::npos) << "one sequence has no mean row";
  const nlohmann::json got = nlohmann::json::parse(slurp(json));
  ASSERT_EQ(got["sequences"].size(), 1u);
  expect_metrics_match(got["sequences"][0], want["walk_a"], "walk_a");
  // Per-frame arrays are there with the right lengths (jitter: T - 3).
  EXPECT_EQ(got["sequences"][0]["per_frame"]["mpjpe_m"].size(), 90u);
  EXPECT_EQ(got["sequences"][0]["per_frame"]["jitter_km_s3"].size(), 87u);
  EXPECT_EQ(got["sequences"][0]["per_joint"]["angular_error_deg"].size(), 24u);
  EXPECT_EQ(got["sequences"][0]["episodes"].size(), 2u);
}

TEST_F(EvalCli, BatchPairsByNameAndAveragesUnweighted) {
  const nlohmann::json want = nlohmann::json::parse(slurp(kEvalData / "expected.json"));
  const fs::path json = dir_ / "out.json";
  const Result r = cli(data("results") + " --truth " + data("sensors") + " --json " + json.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("walk_a"), std::string::npos);
  EXPECT_NE(r.out.find("walk_b"), std::string::npos);
  EXPECT_NE(r.out.find("mean"), std::string::npos);
  const nlohmann::json got = nlohmann::json::parse(slurp(json));
  ASSERT_EQ(got["sequences"].size(), 2u);
  expect_metrics_match(got["sequences"][0], want["walk_a"], "walk_a");
  expect_metrics_match(got["sequences"][1], want["walk_b"], "walk_b");
  // Spec §9.2: unweighted mean over sequences (the sequences have 90 and 60 frames).
  const double mean = (want["walk_a"]["mpjpe_m"].get<double>() + want["walk_b"]["mpjpe_m"].get<double>()) / 2;
  EXPECT_NEAR(got["mean"]["mpjpe_m"].get<double>(), mean, 1e-6);
}

TEST_F(EvalCli, IdenticalMotionGivesZeroErrors) {
  // The truth's own pose as the prediction: every error is zero.
  const fs::path json = dir_ / "out.json";
  const std::string make = "/usr/bin/python3 -c \"import numpy as np; s=np.load('" + data("sensors/walk_b.npz") +
                           "'); np.savez('" + (dir_ / "same.npz").string() + "', pose=s['gt_pose'], tran=s['gt_tran'])\"";
  if (run(make).exit_code != 0) GTEST_SKIP() << "/usr/bin/python3 with numpy is needed to build the input";
  const Result r = cli((dir_ / "same.npz").string() + " --truth " + data("sensors/walk_b.npz") + " --json " + json.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json m = nlohmann::json::parse(slurp(json))["sequences"][0];
  EXPECT_LT(m["mpjpe_m"].get<double>(), 1e-7);
  EXPECT_LT(m["pa_mpjpe_m"].get<double>(), 1e-6);
  EXPECT_LT(m["angular_error_deg"].get<double>(), 1e-3);
  EXPECT_LT(m["translation_error_m"]["none"].get<double>(), 1e-9);
  EXPECT_NEAR(m["jitter_km_s3"].get<double>(), m["truth_jitter_km_s3"].get<double>(), 1e-9);
}

TEST_F(EvalCli, WritesSvgFilesAndOneSelfContainedReport) {
  const fs::path svg = dir_ / "svg", html = dir_ / "report.html";
  const Result r = cli(data("results") + " --truth " + data("sensors") + " --svg-dir " + svg.string() + " --report " +
                       html.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* f : {"summary_per_sequence.svg", "walk_a_error_over_time.svg", "walk_a_confidence_contact.svg",
                        "walk_b_per_joint_error.svg", "walk_b_translation_error_over_time.svg"}) {
    const std::string text = slurp(svg / f);
    EXPECT_EQ(text.rfind("<svg", 0), 0u) << f;
    EXPECT_NE(text.find("</svg>"), std::string::npos) << f;
  }
  // Episodes are marked on the confidence plot.
  EXPECT_NE(slurp(svg / "walk_a_confidence_contact.svg").find("occlude:left_arm:30-45"), std::string::npos);
  const std::string page = slurp(html);
  EXPECT_NE(page.find("<!DOCTYPE html>"), std::string::npos);
  // Self-contained: no external scripts, styles or images.
  EXPECT_EQ(page.find("src=\"http"), std::string::npos);
  EXPECT_EQ(page.find("href=\"http"), std::string::npos);
  EXPECT_EQ(page.find("<script src"), std::string::npos);
  EXPECT_GT(page.size(), 500000u) << "three.js is embedded";
}

TEST_F(EvalCli, ReportRendersInHeadlessChromium) {
  if (!have_browser()) GTEST_SKIP() << kNeedsBrowser;
  const fs::path html = dir_ / "report.html", png = dir_ / "report.png";
  ASSERT_EQ(cli(data("results") + " --truth " + data("sensors") + " --report " + html.string()).exit_code, 0);
  const Result r = run("node " + web_check("report_check.mjs").string() + " " + html.string() + " " + png.string());
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("report ok"), std::string::npos) << r.out << r.err;
  EXPECT_GT(fs::file_size(png), 10000u);
}

TEST_F(EvalCli, HelpExplainsEveryOption) {
  const Result r = cli("--help");
  ASSERT_EQ(r.exit_code, 0);
  for (const char* o : {"--truth", "--body", "--regressor", "--json", "--report", "--svg-dir", "--dataset", "--data",
                        "--weights", "--no-translation"})
    EXPECT_NE(r.out.find(o), std::string::npos) << o;
}

TEST_F(EvalCli, FrameCountMismatchNamesBothFiles) {
  expect_error(data("results/walk_b.npz") + " --truth " + data("broken/short_truth.npz"), "expected equal frame counts");
  expect_error(data("results/walk_b.npz") + " --truth " + data("broken/short_truth.npz"), "short_truth.npz");
}

TEST_F(EvalCli, MissingTruthPoseIsNamed) {
  expect_error(data("results/walk_b.npz") + " --truth " + data("broken/no_gt.npz"), "no array 'gt_pose'");
}

TEST_F(EvalCli, WrongPoseShapeIsNamed) {
  expect_error(data("broken/bad_pose_shape.npz") + " --truth " + data("sensors/walk_b.npz"), "[60,23,3,3]");
}

TEST_F(EvalCli, BadEpisodeIsNamed) {
  expect_error(data("results/walk_b.npz") + " --truth " + data("broken/bad_episode.npz"), "episodes[0] is 'dark:40'");
}

TEST_F(EvalCli, RegressorNeedsAMeshBody) {
  expect_error(data("results/walk_b.npz") + " --truth " + data("sensors/walk_b.npz") + " --regressor " +
                   data("broken/regressor_10x6890.npy"),
               "--regressor needs --body");
}

TEST_F(EvalCli, RegressorShapeIsChecked) {
  const std::string body = (fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "smpl_synth.npz").string();
  expect_error(data("results/walk_b.npz") + " --truth " + data("sensors/walk_b.npz") + " --body " + body +
                   " --regressor " + data("broken/regressor_10x6890.npy"),
               "expected [>=14,6890]");
}

TEST_F(EvalCli, BatchNeedsTruthOfTheSameName) {
  fs::create_directories(dir_ / "results");
  fs::copy_file(kEvalData / "results" / "walk_a.npz", dir_ / "results" / "other.npz");
  expect_error((dir_ / "results").string() + " --truth " + data("sensors"), "no sensor file of the same name");
  expect_error((dir_ / "results").string() + " --truth " + data("sensors/walk_a.npz"), "expected a directory");
}

TEST_F(EvalCli, UsageErrors) {
  expect_error(data("results/walk_a.npz"), "--truth is required");
  expect_error("--dataset aist --data " + kEvalData.string() + " --weights " + data("expected.json") + " " +
                   data("results/walk_a.npz"),
               "--dataset runs the estimator itself");
  expect_error("--dataset h36m --data " + kEvalData.string() + " --weights " + data("expected.json"),
               "expected totalcapture, aist, 3dpw or 3dpw-occ");
}

}  // namespace
}  // namespace robustcap

namespace robustcap {
namespace {

// The dataset protocol on test sets built from the authors' reference vectors, whose truth is the
// authors' own online output (tests/fixtures/make_testset_fixtures.py): the same weights and body
// must reproduce it, so every error is zero up to float rounding, once per dataset's plumbing.
class EvalDatasetCli : public EvalCli {
 protected:
  nlohmann::json run_dataset(const std::string& dataset, const std::string& dir) {
    const fs::path json = dir_ / (dataset + ".json");
    const fs::path ref = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference";
    const Result r = cli("--dataset " + dataset + " --data " + data("testsets/" + dir) + " --weights " +
                         (ref / "w64" / "weights.pt").string() + " --body " + (ref / "smpl_synth.npz").string() +
                         " --json " + json.string());
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("online pass only"), std::string::npos) << r.out;
    return nlohmann::json::parse(slurp(json));
  }
  static void expect_zero_pose_error(const nlohmann::json& m) {
    EXPECT_LT(m["mpjpe_m"].get<double>(), 1e-4);
    EXPECT_LT(m["pa_mpjpe_m"].get<double>(), 1e-4);
    EXPECT_LT(m["pve_m"].get<double>(), 1e-4);
    EXPECT_LT(m["angular_error_deg"].get<double>(), 0.01);
    EXPECT_LT(m["sip_error_deg"].get<double>(), 0.01);
  }
};

TEST_F(EvalDatasetCli, TotalCaptureUsesFirstFrameAndDropsSequence2) {
  const nlohmann::json j = run_dataset("totalcapture", "totalcapture");
  ASSERT_EQ(j["sequences"].size(), 1u) << "the entry with seq_index 2 is excluded";
  const auto& m = j["sequences"][0];
  EXPECT_EQ(m["name"].get<std::string>(), "s1_acting1_cam1");
  expect_zero_pose_error(m);
  // first_frame = true puts the root at rnn6's output, which the truth (the authors' run) shares.
  EXPECT_LT(m["translation_error_m"]["none"].get<double>(), 1e-4);
  EXPECT_LT(m["translation_error_m"]["last"].get<double>(), 1e-4);
}

TEST_F(EvalDatasetCli, AistUsesFirstTranAndNotAligned) {
  const nlohmann::json j = run_dataset("aist", "aist");
  ASSERT_EQ(j["sequences"].size(), 1u) << "the entry in not_aligned.txt is excluded";
  expect_zero_pose_error(j["sequences"][0]);
  EXPECT_LT(j["sequences"][0]["translation_error_m"]["none"].get<double>(), 1e-4);
}

TEST_F(EvalDatasetCli, ThreeDpwSkipsTranslation) {
  const nlohmann::json j = run_dataset("3dpw", "3dpw");
  ASSERT_EQ(j["sequences"].size(), 1u);
  EXPECT_TRUE(j["sequences"][0]["translation_error_m"]["none"].is_null());
  // Flat floor off changes only the root; the pose does not depend on it.
  expect_zero_pose_error(j["sequences"][0]);
}

TEST_F(EvalDatasetCli, MalformedTestSetsAreNamed) {
  const std::string weights = (fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt").string();
  expect_error("--dataset aist --data " + data("testsets/broken") + " --weights " + weights,
               "imu_acc[0] is [150,5,3], expected [150,6,3]");
  expect_error("--dataset aist --data " + kEvalData.string() + " --weights " + weights, "test.pt: no such file");
  expect_error("--dataset aist --weights " + weights, "--dataset needs --data");
}

}  // namespace
}  // namespace robustcap
