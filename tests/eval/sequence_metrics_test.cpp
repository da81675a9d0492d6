// evaluate_sequence on bodies with hand-computable answers: a rigid root rotation, a single-joint
// rotation, the H36M regressor path with a mesh, and the shape checks.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/metrics.h"

namespace robustcap::eval {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

struct Motion {
  std::vector<Mat3f> pose;
  std::vector<Vec3f> tran;
  MotionView view() const { return {pose, tran, static_cast<int>(tran.size())}; }
};

Motion rest_motion(int frames) {
  Motion m;
  m.pose.assign(static_cast<std::size_t>(frames) * body::kNumJoints, Mat3f::Identity());
  for (int t = 0; t < frames; ++t) m.tran.emplace_back(0.1f * t, 0, 3);
  return m;
}

TEST(EvaluateSequence, RootRotationIsRigid) {
  const body::BodyModel body = body::BodyModel::default_body();
  const MetricsModel model(body);
  const Motion truth = rest_motion(5);
  Motion predicted = truth;
  const float angle = 0.3f;
  const Mat3f R = Eigen::AngleAxisf(angle, Vec3f::UnitY()).toRotationMatrix();
  for (int t = 0; t < 5; ++t) predicted.pose[static_cast<std::size_t>(t) * body::kNumJoints] = R;
  const SequenceMetrics m = evaluate_sequence(model, predicted.view(), truth.view());
  // Every global rotation is off by the root's angle.
  EXPECT_NEAR(m.angular_error_deg, angle * kRadToDeg, 1e-4);
  EXPECT_NEAR(m.sip_error_deg, angle * kRadToDeg, 1e-4);
  // MPJPE by hand: mean over the rest joints of |R p - p|.
  double expected = 0;
  for (const auto& p : body.rest_joints()) expected += (R * p - p).norm();
  expected /= body::kNumJoints;
  EXPECT_NEAR(m.mpjpe_m, expected, 1e-6);
  EXPECT_NEAR(m.joint_position_error_cm, expected * 100, 1e-4);
  // A rigid rotation is removed by Procrustes.
  EXPECT_LT(m.pa_mpjpe_m, 1e-6);
  EXPECT_EQ(m.keypoint_set, KeypointSet::kSmplJoints24);
  EXPECT_TRUE(m.has_translation);
  EXPECT_NEAR(m.translation_error_m[0], 0.0, 1e-9);
  // Static poses: no jitter.
  EXPECT_NEAR(m.jitter_km_s3, 0.0, 1e-9);
  ASSERT_EQ(m.jitter_per_frame_km_s3.size(), 2u);
}

TEST(EvaluateSequence, ElbowRotationMovesOnlyTheForearmChain) {
  const body::BodyModel body = body::BodyModel::default_body();
  const MetricsModel model(body);
  const Motion truth = rest_motion(3);
  Motion predicted = truth;
  const float angle = 0.5f;
  const Mat3f R = Eigen::AngleAxisf(angle, Vec3f::UnitZ()).toRotationMatrix();
  const int elbow = body::index(body::Joint::kLeftElbow);
  for (int t = 0; t < 3; ++t) predicted.pose[static_cast<std::size_t>(t * body::kNumJoints + elbow)] = R;
  const SequenceMetrics m = evaluate_sequence(model, predicted.view(), truth.view());
  // Joints 18, 20, 22 are off by the angle, the others not; SIP joints untouched.
  EXPECT_NEAR(m.angular_error_deg, 3 * angle * kRadToDeg / 24, 1e-4);
  EXPECT_NEAR(m.sip_error_deg, 0.0, 1e-6);
  EXPECT_NEAR(m.angular_error_per_joint_deg[18], angle * kRadToDeg, 1e-4);
  EXPECT_NEAR(m.angular_error_per_joint_deg[16], 0.0, 1e-6);
  const Vec3f e = body.rest_joints()[18];
  double expected = 0;
  for (int j : {20, 22}) expected += (R * (body.rest_joints()[j] - e) - (body.rest_joints()[j] - e)).norm();
  EXPECT_NEAR(m.mpjpe_m, expected / 24, 1e-6);
  EXPECT_NEAR(m.position_error_per_joint_cm[19], 0.0, 1e-6);
}

TEST(EvaluateSequence, RegressorKeypointsAndMesh) {
  const body::BodyModel body = body::BodyModel::load_smpl_npz(std::string(ROBUSTCAP_TEST_DATA_DIR) + "/reference/smpl_synth.npz");
  ASSERT_TRUE(body.has_mesh());
  const auto V = static_cast<std::int64_t>(body.rest_vertices().size());
  // A 17-row regressor: row k averages vertices k*7 .. k*7+6.
  std::vector<float> regressor(static_cast<std::size_t>(17 * V), 0.0f);
  for (int k = 0; k < 17; ++k)
    for (int v = 0; v < 7; ++v) regressor[static_cast<std::size_t>(k * V + k * 7 + v)] = 1.0f / 7;
  const MetricsModel model(body, regressor, 17, V, "test regressor");
  EXPECT_EQ(model.num_keypoints(), 14);
  const Motion truth = rest_motion(2);
  Motion predicted = truth;
  const Mat3f R = Eigen::AngleAxisf(0.4f, Vec3f(1, 1, 0).normalized()).toRotationMatrix();
  for (int t = 0; t < 2; ++t) predicted.pose[static_cast<std::size_t>(t) * body::kNumJoints] = R;
  const SequenceMetrics m = evaluate_sequence(model, predicted.view(), truth.view());
  EXPECT_EQ(m.keypoint_set, KeypointSet::kH36m14);
  // PVE by hand: the whole mesh rotates about the root joint (the origin).
  double pve = 0;
  for (const auto& v : body.rest_vertices()) pve += (R * v - v).norm();
  EXPECT_NEAR(m.pve_m, pve / static_cast<double>(V), 1e-5);
  // Pelvis-centred keypoints of a rigidly rotated body: PA removes it all, MPJPE does not.
  EXPECT_LT(m.pa_mpjpe_m, 1e-5);
  EXPECT_GT(m.mpjpe_m, 1e-3);
  EXPECT_EQ(m.mpjpe_per_keypoint_m[0], 0.0);  // keypoint 0 is the centre
}

TEST(EvaluateSequence, RejectsBadInputs) {
  const body::BodyModel body = body::BodyModel::default_body();
  const MetricsModel model(body);
  const Motion a = rest_motion(4), b = rest_motion(3);
  EXPECT_THROW(evaluate_sequence(model, a.view(), b.view()), Error);
  MotionView short_pose = a.view();
  short_pose.pose = short_pose.pose.first(10);
  EXPECT_THROW(evaluate_sequence(model, short_pose, a.view()), Error);
  const Motion empty = rest_motion(0);
  EXPECT_THROW(evaluate_sequence(model, empty.view(), empty.view()), Error);
  std::vector<float> reg(10);
  EXPECT_THROW(MetricsModel(body, reg, 1, 10, "r"), Error);  // no mesh
}

TEST(MeanOverSequences, IsUnweighted) {
  SequenceMetrics a, b;
  a.frames = 100;
  a.mpjpe_m = 0.01;
  b.frames = 10;
  b.mpjpe_m = 0.03;
  const std::vector<SequenceMetrics> both = {a, b};
  EXPECT_NEAR(mean_over_sequences(both).mpjpe_m, 0.02, 1e-12);
  EXPECT_THROW(mean_over_sequences(std::span<const SequenceMetrics>{}), Error);
  b.keypoint_set = KeypointSet::kH36m14;
  const std::vector<SequenceMetrics> mixed = {a, b};
  EXPECT_THROW(mean_over_sequences(mixed), Error);
}

}  // namespace
}  // namespace robustcap::eval
