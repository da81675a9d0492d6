// eval::run_suite and its summary: every condition runs on every clip, the numbers are a function of
// the clip and the seed alone (not of the clip order or the thread count), vision off means every
// frame in the low regime, and the tables are unweighted means over clips and then over groups.
#include "robustcap/eval/benchmark_suite.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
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
