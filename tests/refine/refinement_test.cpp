// The refinement end to end on a synthetic sequence (refine/refinement.h): a procedural walk seen by
// a framing camera with the synthesis layer's keypoint noise, an "online" estimate that is the
// truth with smooth rotation errors and a root offset. The fit must pull the landmarks onto the
// keypoints and the joints toward the truth; without keypoints it must change nothing; the gate
// and bad inputs behave as documented.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/refine/refinement.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::refine {
namespace {

constexpr int kJ = body::kNumJoints;

struct Scene {
  body::BodyModel body = body::BodyModel::default_body();
  synth::SensorSequence sensors;
  std::vector<float> kp2d, imu_ori;
  fusion::SequenceResult truth, online;
  RefineInputs inputs;
};

Scene make_scene(int frames) {
  Scene s;
  synth::WalkOptions walk;
  walk.frames = frames;
  const motion::Motion motion = synth::make_walking_motion(walk);
  std::vector<math::Vec3f> joints(static_cast<std::size_t>(frames) * kJ);
  std::array<math::Mat3f, kJ> global;
  for (int t = 0; t < frames; ++t) {
    body::forward_kinematics(s.body, std::span(motion.frame_rotations(t), kJ), motion.root_positions[static_cast<std::size_t>(t)],
                             global, std::span(joints).subspan(static_cast<std::size_t>(t) * kJ, kJ));
  }
  const synth::Camera camera = synth::framing_camera(joints, motion.local_rotations[0]);
  std::mt19937_64 rng(4);
  synth::synthesize_sensors(s.body, motion, camera, {}, nullptr, {}, rng, s.sensors);
  for (const auto& kp : s.sensors.kp2d) s.kp2d.insert(s.kp2d.end(), {kp.x(), kp.y(), kp.z()});
  for (const auto& R : s.sensors.imu_ori) {
    for (int k = 0; k < 9; ++k) s.imu_ori.push_back(R(k / 3, k % 3));
  }
  s.truth.frames = frames;
  s.truth.pose = s.sensors.gt_pose;
  s.truth.p_camera_root = s.sensors.gt_tran;
  s.truth.confidence.assign(static_cast<std::size_t>(frames), 1.0f);
  s.truth.contact.assign(static_cast<std::size_t>(frames), {0.0f, 0.0f});
  s.truth.regime.assign(static_cast<std::size_t>(frames), fusion::ConfidenceRegime::kHigh);
  // The online estimate: every joint off by a slowly turning rotation of about 8 degrees, the root 4 cm off.
  s.online = s.truth;
  std::normal_distribution<float> normal(0.0f, 1.0f);
  std::array<math::Vec3f, kJ> phase;
  for (auto& p : phase) p = math::Vec3f(normal(rng), normal(rng), normal(rng));
  for (int t = 0; t < frames; ++t) {
    for (int j = 0; j < kJ; ++j) {
      const math::Vec3f aa = 0.14f * math::Vec3f(std::sin(0.05f * t + phase[j].x()), std::cos(0.04f * t + phase[j].y()),
                                                 std::sin(0.03f * t + phase[j].z()));
      auto& R = s.online.pose[static_cast<std::size_t>(t) * kJ + static_cast<std::size_t>(j)];
      R = R * math::axis_angle_to_matrix(aa);
    }
    s.online.p_camera_root[static_cast<std::size_t>(t)] += math::Vec3f(0.03f, -0.02f, 0.02f);
  }
  s.inputs.source = "synthetic.npz";
  s.inputs.frames = frames;
  s.inputs.kp2d = s.kp2d;
  s.inputs.imu_ori = s.imu_ori;
  s.inputs.K = camera.K.cast<double>();
  return s;
}

// Root-aligned mean joint error (m) of `result` against the truth.
double mpjpe_m(const Scene& s, const fusion::SequenceResult& result) {
  double sum = 0;
  std::array<math::Mat3f, kJ> g;
  std::array<math::Vec3f, kJ> a, b;
  for (int t = 0; t < result.frames; ++t) {
    body::forward_kinematics(s.body, std::span(result.pose).subspan(static_cast<std::size_t>(t) * kJ, kJ), math::Vec3f::Zero(), g, a);
    body::forward_kinematics(s.body, std::span(s.truth.pose).subspan(static_cast<std::size_t>(t) * kJ, kJ), math::Vec3f::Zero(), g, b);
    for (int j = 0; j < kJ; ++j) sum += (a[static_cast<std::size_t>(j)] - b[static_cast<std::size_t>(j)]).norm();
  }
  return sum / (result.frames * kJ);
}

TEST(Refinement, PullsTheLandmarksOntoTheKeypointsAndTheJointsTowardTheTruth) {
  const Scene s = make_scene(90);
  const PosePrior prior = load_pose_prior(ROBUSTCAP_TEST_DATA_DIR "/refine/gmm.npz");
  for (const ImuTerm imu : {ImuTerm::kRotationDistance, ImuTerm::kOriginal}) {
    RefineOptions options;
    options.imu_term = imu;
    options.window_frames = 40;  // three windows: the chaining is exercised
    RefineReport report;
    int calls = 0;
    const fusion::SequenceResult refined =
        refine_sequence(s.body, prior, s.inputs, s.online, options, &report, [&](int done, int total) {
          ++calls;
          EXPECT_EQ(total, 90);
          EXPECT_LE(done, total);
        });
    EXPECT_EQ(calls, 3);
    EXPECT_EQ(report.windows, 3);
    EXPECT_EQ(report.frames_fitted, 90);
    EXPECT_FALSE(report.gated);
    const double before = mpjpe_m(s, s.online), after = mpjpe_m(s, refined);
    EXPECT_LT(after, 0.8 * before) << "MPJPE " << before << " -> " << after;
    EXPECT_LT(report.reprojection_px_after, 0.5 * report.reprojection_px_before)
        << report.reprojection_px_before << " -> " << report.reprojection_px_after;
    EXPECT_LT(report.after.total(), report.before.total());
    EXPECT_LT(report.after.value[static_cast<int>(Term::kReprojection)], report.before.value[static_cast<int>(Term::kReprojection)]);
    // The report is the evaluation of the returned result.
    const TermCosts again = evaluate_terms(s.body, prior, s.inputs, s.online, refined, options);
    for (int k = 0; k < kNumTerms; ++k) EXPECT_DOUBLE_EQ(again.value[static_cast<std::size_t>(k)], report.after.value[static_cast<std::size_t>(k)]);
    EXPECT_EQ(refined.confidence, s.online.confidence);
  }
}

TEST(Refinement, WithoutKeypointsChangesNothing) {
  Scene s = make_scene(30);
  for (std::size_t i = 2; i < s.kp2d.size(); i += 3) s.kp2d[i] = 0.0f;
  const PosePrior prior = load_pose_prior(ROBUSTCAP_TEST_DATA_DIR "/refine/gmm.npz");
  RefineReport report;
  const fusion::SequenceResult refined = refine_sequence(s.body, prior, s.inputs, s.online, {}, &report);
  EXPECT_EQ(report.frames_fitted, 0);
  for (std::size_t i = 0; i < refined.pose.size(); ++i) EXPECT_EQ(refined.pose[i], s.online.pose[i]) << i;
  EXPECT_EQ(refined.p_camera_root, s.online.p_camera_root);
}

TEST(Refinement, TheGateKeepsTheOnlineResult) {
  const Scene s = make_scene(20);
  const PosePrior prior = load_pose_prior(ROBUSTCAP_TEST_DATA_DIR "/refine/gmm.npz");
  RefineOptions options;
  options.gate = 1e-3;  // frame 0's mean reprojection term is far above this
  RefineReport report;
  const fusion::SequenceResult refined = refine_sequence(s.body, prior, s.inputs, s.online, options, &report);
  EXPECT_TRUE(report.gated);
  EXPECT_EQ(refined.p_camera_root, s.online.p_camera_root);
}

TEST(Refinement, RefusesMismatchedOrNonFiniteInputsByName) {
  Scene s = make_scene(20);
  const PosePrior prior = load_pose_prior(ROBUSTCAP_TEST_DATA_DIR "/refine/gmm.npz");
  fusion::SequenceResult shorter = s.online;
  shorter.frames = 19;
  try {
    refine_sequence(s.body, prior, s.inputs, shorter);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(std::string(e.what()).find("synthetic.npz has 20 frames, the online result has 19"), std::string::npos) << e.what();
  }
  s.kp2d[3 * 33 * 5 + 3 * 7] = std::nanf("");
  try {
    refine_sequence(s.body, prior, s.inputs, s.online);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kValue);
    EXPECT_NE(std::string(e.what()).find("kp2d frame 5 landmark 7 is not finite"), std::string::npos) << e.what();
  }
  io::NpzFile no_k("take.npz");
  EXPECT_THROW(read_camera_intrinsics(no_k), Error);
  EXPECT_THROW(parse_intrinsics("1000,1000,960"), Error);
  const math::Mat3d K = parse_intrinsics("1000,990,960.5,540");
  EXPECT_EQ(K(1, 1), 990);
  EXPECT_EQ(K(0, 2), 960.5);
}

}  // namespace
}  // namespace robustcap::refine
