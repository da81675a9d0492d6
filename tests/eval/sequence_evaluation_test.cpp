// eval::evaluate_result (the report of one result against its truth): a perfect result scores
// zero, an offset root scores exactly that offset, and mismatched inputs are refused naming both
// sides.
#include <gtest/gtest.h>

#include <random>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/eval/sequence_evaluation.h"

namespace robustcap::eval {
namespace {

constexpr int kFrames = 12;

// A random but valid motion: rotations from random axis-angles, a wandering root.
void random_motion(std::mt19937& rng, std::vector<Mat3f>& pose, std::vector<Vec3f>& tran) {
  std::normal_distribution<float> n(0.0f, 0.5f);
  pose.resize(static_cast<std::size_t>(kFrames) * body::kNumJoints);
  tran.resize(kFrames);
  for (auto& R : pose) {
    const Vec3f w(n(rng), n(rng), n(rng));
    R = Eigen::AngleAxisf(w.norm(), w.normalized()).toRotationMatrix();
  }
  for (int t = 0; t < kFrames; ++t) tran[t] = Vec3f(0.1f * t, n(rng), 3.0f + n(rng));
}

struct Fixture {
  body::BodyModel body = body::BodyModel::default_body();
  fusion::SequenceResult result;
  TruthSequence truth;
  Fixture() {
    std::mt19937 rng(5);
    random_motion(rng, truth.gt_pose, truth.gt_tran);
    truth.frames = kFrames;
    result.frames = kFrames;
    result.pose = truth.gt_pose;
    result.p_camera_root = truth.gt_tran;
    result.confidence.assign(kFrames, 0.9f);
    result.contact.assign(kFrames, {0.2f, 0.8f});
    truth.episodes.push_back(parse_episode_mark("lost:3-6", "test"));
  }
};

TEST(EvaluateResult, PerfectResultScoresZeroAndCarriesTheSeries) {
  Fixture f;
  const MetricsModel model(f.body);
  const SequenceReport r = evaluate_result(model, "seq", f.result, f.truth);
  EXPECT_EQ(r.name, "seq");
  EXPECT_EQ(r.metrics.frames, kFrames);
  EXPECT_LT(r.metrics.mpjpe_m, 1e-6);
  EXPECT_LT(r.metrics.angular_error_deg, 1e-2);
  EXPECT_TRUE(r.metrics.has_translation);
  EXPECT_LT(r.metrics.translation_error_m[0], 1e-7);
  EXPECT_EQ(r.confidence, f.result.confidence);
  ASSERT_EQ(r.contact.size(), static_cast<std::size_t>(kFrames));
  EXPECT_EQ(r.contact[4][1], 0.8f);
  ASSERT_EQ(r.episodes.size(), 1u);
  EXPECT_EQ(r.episodes[0].kind, "lost");
  EXPECT_EQ(r.predicted_joints.size(), static_cast<std::size_t>(kFrames) * body::kNumJoints);
  EXPECT_EQ(r.predicted_joints, r.true_joints);
}

TEST(EvaluateResult, ConstantRootOffsetIsTheTranslationErrorAndLeavesThePose) {
  Fixture f;
  const Vec3f offset(0.3f, -0.4f, 0.0f);  // 0.5 m
  for (auto& p : f.result.p_camera_root) p += offset;
  const MetricsModel model(f.body);
  const SequenceReport r = evaluate_result(model, "seq", f.result, f.truth);
  EXPECT_NEAR(r.metrics.translation_error_m[0], 0.5, 1e-5);  // none
  EXPECT_NEAR(r.metrics.translation_error_m[1], 0.0, 1e-5);  // first-frame aligned
  EXPECT_LT(r.metrics.mpjpe_m, 1e-6) << "pose metrics are root-relative";
  // The 3D view keeps the translation: every predicted joint is shifted by the offset.
  EXPECT_NEAR((r.predicted_joints[7] - r.true_joints[7] - offset).norm(), 0.0f, 1e-5f);
}

TEST(EvaluateResult, NoTranslationWhenOffOrMissing) {
  Fixture f;
  const MetricsModel model(f.body);
  SequenceEvaluationOptions off;
  off.evaluate_translation = false;
  EXPECT_FALSE(evaluate_result(model, "a", f.result, f.truth, off).metrics.has_translation);
  f.result.p_camera_root.clear();
  const SequenceReport r = evaluate_result(model, "b", f.result, f.truth);
  EXPECT_FALSE(r.metrics.has_translation);
  EXPECT_NEAR(r.predicted_joints[0].norm(), 0.0f, 1e-6f) << "no translation: root at the origin";
}

TEST(EvaluateResult, FrameCountMismatchNamesBoth) {
  Fixture f;
  f.truth.frames = kFrames - 1;
  f.truth.gt_pose.resize(static_cast<std::size_t>(kFrames - 1) * body::kNumJoints);
  f.truth.gt_tran.resize(kFrames - 1);
  const MetricsModel model(f.body);
  SequenceEvaluationOptions names;
  names.result_name = "r.npz";
  names.truth_name = "t.npz";
  try {
    evaluate_result(model, "seq", f.result, f.truth, names);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    const std::string m = e.what();
    EXPECT_NE(m.find("r.npz: pose has 12 frames but t.npz: gt_pose has 11"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace robustcap::eval
