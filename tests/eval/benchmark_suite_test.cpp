// eval::run_suite and its summary: every condition runs on every clip, the numbers are a function of
// the clip and the seed alone (not of the clip order or the thread count), vision off means every
// frame in the low regime, and the tables are unweighted means over clips and then over groups.
#include "robustcap/eval/benchmark_suite.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
#include "robustcap/io/torch_checkpoint.h"
#include "robustcap/synth/procedural_motion.h"

namespace robustcap::eval {
namespace {

const body::BodyModel& body() {
  static const body::BodyModel b = body::BodyModel::default_body();
  return b;
}

const fusion::MethodWeights& weights() {
  static const fusion::MethodWeights w =
      fusion::MethodWeights::load(std::string(ROBUSTCAP_TEST_DATA_DIR) + "/reference/w64/weights.pt");
  return w;
}

SuiteClip walk_clip(const std::string& name, const std::string& group, int frames, float turn) {
  synth::WalkOptions w;
  w.frames = frames;
  w.turn_deg_per_s = turn;
  SuiteClip clip{name, group, synth::make_walking_motion(w)};
  clip.motion.source = name;
  return clip;
}

std::vector<SuiteClip> three_clips() {
  return {walk_clip("walk_a", "lab 1", 150, 0.0f), walk_clip("walk_b", "lab 1", 120, 30.0f),
          walk_clip("walk_c", "lab 2", 180, -20.0f)};
}

const SuiteRun& find(const SuiteResults& r, const std::string& clip, const std::string& condition) {
  for (const SuiteRun& run : r.runs)
    if (run.clip == clip && run.condition == condition) return run;
  throw std::runtime_error("no run " + clip + "/" + condition);
}

TEST(Suite, RunsEveryConditionOnEveryClipReproducibly) {
  const auto clips = three_clips();
  SuiteOptions options;
  options.threads = 2;
  const SuiteResults a = run_suite(weights(), body(), clips, options);
  ASSERT_EQ(a.conditions, (std::vector<std::string>{"imu_only", "none", "light", "heavy"}));
  ASSERT_EQ(a.groups, (std::vector<std::string>{"lab 1", "lab 2"}));
  ASSERT_EQ(a.runs.size(), 12u);
  for (const SuiteRun& run : a.runs) {
    SCOPED_TRACE(run.clip + "/" + run.condition);
    const int T = run.frames;
    EXPECT_EQ(run.regime_frames[0] + run.regime_frames[1] + run.regime_frames[2], T);
    EXPECT_TRUE(std::isfinite(run.mpjpe_mm) && run.mpjpe_mm > 0);
    EXPECT_TRUE(std::isfinite(run.pa_mpjpe_mm) && run.pa_mpjpe_mm > 0);
    EXPECT_TRUE(std::isfinite(run.root_error_cm));
    // The regimes' errors add up to the clip's MPJPE (every frame is in exactly one).
    const double sum = run.regime_mpjpe_sum_mm[0] + run.regime_mpjpe_sum_mm[1] + run.regime_mpjpe_sum_mm[2];
    EXPECT_NEAR(sum / T, run.mpjpe_mm, 1e-6 * run.mpjpe_mm);
  }
  // Vision off: every frame runs on the inertial joints.
  for (const auto& c : clips) {
    const SuiteRun& imu = find(a, c.name, "imu_only");
    EXPECT_EQ(imu.regime_frames[static_cast<int>(fusion::ConfidenceRegime::kLow)], imu.frames);
    // A clean camera keeps nearly every frame in the top regime; heavy failures push many out.
    const SuiteRun& none = find(a, c.name, "none");
    const SuiteRun& heavy = find(a, c.name, "heavy");
    EXPECT_GT(none.regime_frames[static_cast<int>(fusion::ConfidenceRegime::kHigh)], 0.8 * none.frames);
    EXPECT_LT(heavy.regime_frames[static_cast<int>(fusion::ConfidenceRegime::kHigh)],
              none.regime_frames[static_cast<int>(fusion::ConfidenceRegime::kHigh)]);
  }
  // Same clips in another order, one thread: the same numbers, bit for bit.
  std::vector<SuiteClip> reversed(clips.rbegin(), clips.rend());
  options.threads = 1;
  const SuiteResults b = run_suite(weights(), body(), reversed, options);
  for (const SuiteRun& run : a.runs) {
    const SuiteRun& other = find(b, run.clip, run.condition);
    EXPECT_EQ(run.mpjpe_mm, other.mpjpe_mm) << run.clip << "/" << run.condition;
    EXPECT_EQ(run.root_error_cm, other.root_error_cm) << run.clip << "/" << run.condition;
    EXPECT_EQ(run.regime_frames, other.regime_frames) << run.clip << "/" << run.condition;
  }
  // Another seed draws other confidences and failures.
  options.seed = 99;
  const SuiteResults c = run_suite(weights(), body(), clips, options);
  EXPECT_NE(find(a, "walk_a", "heavy").mpjpe_mm, find(c, "walk_a", "heavy").mpjpe_mm);
}

SuiteRun made_up(const std::string& clip, const std::string& group, const std::string& condition, int frames,
                 double mpjpe, std::array<int, 3> regime_frames) {
  SuiteRun r;
  r.clip = clip;
  r.group = group;
  r.condition = condition;
  r.frames = frames;
  r.mpjpe_mm = mpjpe;
  r.pa_mpjpe_mm = mpjpe / 2;
  r.root_error_cm = mpjpe / 10;
  r.regime_frames = regime_frames;
  for (int k = 0; k < 3; ++k) r.regime_mpjpe_sum_mm[k] = mpjpe * regime_frames[k];
  return r;
}

TEST(Suite, SummaryIsTheMeanOverClipsThenOverGroups) {
  SuiteResults r;
  r.groups = {"A", "B"};
  r.conditions = {"heavy"};
  // Group A: a long clip (all high) and a short one (half low); group B: one clip.
  r.runs = {made_up("a1", "A", "heavy", 1000, 40.0, {0, 0, 1000}), made_up("a2", "A", "heavy", 10, 80.0, {5, 0, 5}),
            made_up("b1", "B", "heavy", 100, 100.0, {100, 0, 0})};
  const auto summary = summarize_suite(r);
  ASSERT_EQ(summary.size(), 3u);
  const SuiteSummary& a = summary[0];
  EXPECT_EQ(a.group, "A");
  EXPECT_EQ(a.clips, 2);
  EXPECT_EQ(a.frames, 1010);
  EXPECT_DOUBLE_EQ(a.mpjpe_mm, 60.0);  // unweighted by length (spec §9.2)
  EXPECT_DOUBLE_EQ(a.root_error_cm, 6.0);
  // High regime: a1 (share 1, 40 mm) and a2 (share 0.5, 80 mm) -> (40 + 40) / 1.5.
  EXPECT_NEAR(a.regime_mpjpe_mm[2], 80.0 / 1.5, 1e-12);
  EXPECT_NEAR(a.regime_share[2], 0.75, 1e-12);
  EXPECT_NEAR(a.regime_mpjpe_mm[0], 80.0, 1e-12);  // only a2 has low frames
  EXPECT_TRUE(std::isnan(a.regime_mpjpe_mm[1]));    // no lerp frame at all
  const SuiteSummary& mean = summary[2];
  EXPECT_EQ(mean.group, "mean");
  EXPECT_DOUBLE_EQ(mean.mpjpe_mm, (60.0 + 100.0) / 2);  // each group counts once
  EXPECT_EQ(mean.clips, 3);
  // The text and JSON forms carry the same numbers.
  const std::string text = format_suite_tables(summary, false);
  EXPECT_NE(text.find("A (2 clips)"), std::string::npos) << text;
  EXPECT_NE(text.find("mean over the groups"), std::string::npos) << text;
  EXPECT_NE(text.find("60.0"), std::string::npos) << text;
  const std::string md = format_suite_tables(summary, true);
  EXPECT_NE(md.find("| heavy | 60.0 | 30.0 |"), std::string::npos) << md;
  const nlohmann::json j = suite_to_json(r, summary);
  EXPECT_EQ(j["runs"].size(), 3u);
  EXPECT_DOUBLE_EQ(j["summary"][0]["mpjpe_mm"].get<double>(), 60.0);
  EXPECT_TRUE(j["summary"][0]["regime_mpjpe_mm"]["lerp"].is_null());
}

// The same weights differ by nothing; weights with rnn7's output bias nudged (every predicted
// rotation moves) differ by what an independent computation of the angles and distances gives,
// and the summary is the mean over clips with the worst clip kept.
TEST(Suite, ComparedWeightsDifferByTheirOutputs) {
  const auto clips = three_clips();
  io::TensorMap tensors = io::read_torch_state_dict(std::string(ROBUSTCAP_TEST_DATA_DIR) + "/reference/w64/weights.pt");
  for (float& b : tensors.at("rnn7.linear2.bias").values) b += 0.02f;
  const fusion::MethodWeights nudged = fusion::MethodWeights::from_tensors(tensors, "nudged");
  SuiteOptions options;
  options.vision = {"light"};
  options.compare = {{"same", weights()}, {"nudged", nudged}};
  const SuiteResults r = run_suite(weights(), body(), clips, options);
  ASSERT_EQ(r.runs.size(), 6u);
  for (const SuiteRun& run : r.runs) {
    SCOPED_TRACE(run.clip + "/" + run.condition);
    ASSERT_EQ(run.differences.size(), 2u);
    EXPECT_EQ(run.differences[0].name, "same");
    EXPECT_EQ(run.differences[0].joint_angle_deg, 0.0);
    EXPECT_EQ(run.differences[0].max_root_cm, 0.0);
    EXPECT_GT(run.differences[1].joint_angle_deg, 0.01);
    EXPECT_GE(run.differences[1].max_joint_angle_deg, run.differences[1].joint_angle_deg);
  }
  // Independently: the light run of walk_b, repeated with each weights through the public runner.
  const SuiteRun& light_b = find(r, "walk_b", "light");
  SuiteOptions single = options;
  single.compare.clear();
  const SuiteClip one[] = {clips[1]};
  single.imu_only = false;
  const SuiteResults main_run = run_suite(weights(), body(), one, single);
  const SuiteResults nudged_run = run_suite(nudged, body(), one, single);
  EXPECT_EQ(main_run.runs[0].mpjpe_mm, light_b.mpjpe_mm);  // the main run is unchanged by comparing
  EXPECT_NE(nudged_run.runs[0].mpjpe_mm, light_b.mpjpe_mm);

  const std::vector<DifferenceSummary> summary = summarize_differences(r);
  // Per name: 2 groups x 2 conditions, then 2 "mean" rows.
  ASSERT_EQ(summary.size(), 12u);
  for (const DifferenceSummary& s : summary) {
    if (s.group != "lab 1" || s.condition != "light" || s.name != "nudged") continue;
    const double a = find(r, "walk_a", "light").differences[1].joint_angle_deg;
    const double b = light_b.differences[1].joint_angle_deg;
    EXPECT_EQ(s.clips, 2);
    EXPECT_NEAR(s.joint_angle_deg, (a + b) / 2, 1e-12);
    EXPECT_EQ(s.worst_clip_joint_angle_deg, std::max(a, b));
  }
  const nlohmann::json j = suite_to_json(r, summarize_suite(r));
  EXPECT_EQ(j["differences"].size(), summary.size());
  EXPECT_EQ(j["runs"][0]["differences"].size(), 2u);
  const std::string table = format_difference_tables(summary, true);
  EXPECT_NE(table.find("**nudged against the main weights"), std::string::npos) << table;
}

// The angle reported for a known small rotation is that rotation's angle, resolved far below the
// hundredths of a degree the fast paths are judged by (acos of a float trace could not), and the
// root distance is the offset given.
TEST(Suite, DifferenceOfKnownRotationsAndOffsets) {
  fusion::SequenceResult a, b;
  a.frames = b.frames = 2;
  const double angles_rad[] = {1e-5, 2e-3};
  for (int t = 0; t < 2; ++t) {
    for (int j = 0; j < 24; ++j) {
      const math::Mat3f base = Eigen::AngleAxisf(0.3f * j + t, Eigen::Vector3f(1, 2, 3).normalized()).toRotationMatrix();
      a.pose.push_back(base);
      b.pose.push_back(base * Eigen::AngleAxisd(angles_rad[t], Eigen::Vector3d::UnitY()).toRotationMatrix().cast<float>());
    }
    a.p_camera_root.push_back(math::Vec3f(0.1f, 1.0f, 3.0f));
    b.p_camera_root.push_back(math::Vec3f(0.1f, 1.0f, 3.0f + 0.01f * (t + 1)));
  }
  const OutputDifference d = difference_between("x", a, b);
  const double deg = 180.0 / M_PI;
  EXPECT_NEAR(d.joint_angle_deg, 0.5 * (angles_rad[0] + angles_rad[1]) * deg, 2e-5);
  EXPECT_NEAR(d.max_joint_angle_deg, angles_rad[1] * deg, 2e-5);
  EXPECT_NEAR(d.root_cm, 1.5, 1e-4);
  EXPECT_NEAR(d.max_root_cm, 2.0, 1e-4);
  EXPECT_EQ(difference_between("x", a, a).joint_angle_deg, 0.0);
}

// The fast paths on the bundled model (trained weights, plausible motion), under failing vision:
// what bf16 and int8 change stays within bounds twice as loose as the ones docs/performance.md
// reports for the held-out suite (0.5 and 1.5 degrees, 1 and 3 cm), and bf16 changes less than int8.
TEST(Suite, FastPathsStayNearFp32OnTheBundledModel) {
  const fusion::MethodWeights model =
      fusion::MethodWeights::load(std::string(ROBUSTCAP_SOURCE_DIR) + "/models/default.safetensors");
  const std::vector<SuiteClip> clips = {walk_clip("walk_long", "g", 600, 15.0f), walk_clip("walk_turn", "g", 300, -40.0f)};
  SuiteOptions options;
  options.vision = {"heavy"};
  options.threads = 2;
  options.compare = {{"bf16", model.with_precision(nn::Precision::kBf16)},
                     {"int8", model.with_precision(nn::Precision::kInt8)}};
  const SuiteResults r = run_suite(model, body(), clips, options);
  ASSERT_EQ(r.runs.size(), 4u);
  for (const SuiteRun& run : r.runs) {
    SCOPED_TRACE(run.clip + "/" + run.condition);
    const OutputDifference& bf16 = run.differences[0];
    const OutputDifference& int8 = run.differences[1];
    EXPECT_GT(bf16.joint_angle_deg, 0.0);  // the weights did change
    EXPECT_LT(bf16.joint_angle_deg, 1.0);
    EXPECT_LT(bf16.root_cm, 2.0);
    EXPECT_LT(int8.joint_angle_deg, 3.0);
    EXPECT_LT(int8.root_cm, 6.0);
    EXPECT_LT(bf16.joint_angle_deg, int8.joint_angle_deg);
  }
}

TEST(Suite, RefusesShortClipsAndUnknownPresets) {
  std::vector<SuiteClip> clips = {walk_clip("tiny", "g", kMinSuiteFrames - 1, 0.0f)};
  try {
    run_suite(weights(), body(), clips, {});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tiny"), std::string::npos) << e.what();
  }
  SuiteOptions options;
  options.vision = {"foggy"};
  EXPECT_THROW(options.validate(), Error);
  options.vision = {};
  options.imu_only = false;
  EXPECT_THROW(options.validate(), Error);
}

}  // namespace
}  // namespace robustcap::eval
