// Training shards: documented shapes, labels consistent with the sensors, mirroring.
#include "robustcap/synth/shards.h"

#include <gtest/gtest.h>

#include "robustcap/base/error.h"
#include "robustcap/synth/keypoints.h"
#include "robustcap/synth/mirror.h"
#include "robustcap/synth/procedural_motion.h"
#include "synth/synth_test_util.h"

namespace robustcap::synth {
namespace {

const body::BodyModel& model() {
  static const body::BodyModel m = body::BodyModel::default_body();
  return m;
}

motion::Motion walk(int frames, float turn, const std::string& name) {
  WalkOptions w;
  w.frames = frames;
  w.turn_deg_per_s = turn;
  motion::Motion m = make_walking_motion(w);
  m.source = name;
  return m;
}

TEST(Shards, HaveTheDocumentedShapesAndLabelsConsistentWithTheSensors) {
  testing::ScratchDir dir("shards");
  ShardOptions options;
  options.clip_frames = 50;
  options.clips_per_shard = 3;
  options.seed = 9;
  const motion::Motion a = walk(130, 15.0f, "a");  // trimmed 128 frames: clips of 50, 50, 28
  const motion::Motion b = walk(60, 0.0f, "b");    // 58 frames: 50, 8 (dropped: < 12)
  const std::vector<std::filesystem::path> files = {"a", "b", "missing"};
  int skipped = 0;
  DatasetCallbacks callbacks;
  callbacks.on_skip = [&](const std::filesystem::path&, const std::string&) { ++skipped; };
  const DatasetProgress p = build_dataset(
      files,
      [&](const std::filesystem::path& f) {
        LoadedMotion l;
        if (f == "a") l.motion = a;
        else if (f == "b") l.motion = b;
        else throw Error(ErrorKind::kIo, f.string() + ": cannot open");
        return l;
      },
      model(), nullptr, dir.path(), options, callbacks);
  EXPECT_EQ(p.clips, 4);
  EXPECT_EQ(p.skipped, 1);
  EXPECT_EQ(skipped, 1);
  ASSERT_TRUE(std::filesystem::exists(dir.path() / "shard_00000.npz"));
  ASSERT_TRUE(std::filesystem::exists(dir.path() / "shard_00001.npz"));
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "shard_00002.npz"));

  const io::NpzFile shard = io::read_npz(dir.path() / "shard_00000.npz");
  const int C = 3, N = 50;
  EXPECT_NO_THROW(shard.at_shape("acc_root", {C, N, 6, 3}));
  EXPECT_NO_THROW(shard.at_shape("ori_root", {C, N, 6, 3, 3}));
  EXPECT_NO_THROW(shard.at_shape("joints_root", {C, N, 23, 3}));
  EXPECT_NO_THROW(shard.at_shape("velocity_root", {C, N, 3}));
  EXPECT_NO_THROW(shard.at_shape("velocity_label", {C, N, 3}));
  EXPECT_NO_THROW(shard.at_shape("contact", {C, N, 2}));
  EXPECT_NO_THROW(shard.at_shape("rotations_r6d", {C, N, 24, 6}));
  EXPECT_NO_THROW(shard.at_shape("acc_camera", {C, N, 6, 3}));
  EXPECT_NO_THROW(shard.at_shape("ori_camera", {C, N, 6, 3, 3}));
  EXPECT_NO_THROW(shard.at_shape("kp2d_raw", {C, N, 33, 3}));
  EXPECT_NO_THROW(shard.at_shape("kp2d_normalised", {C, N, 33, 3}));
  EXPECT_NO_THROW(shard.at_shape("joints_camera", {C, N, 23, 3}));
  EXPECT_NO_THROW(shard.at_shape("root_camera", {C, N, 3}));
  EXPECT_NO_THROW(shard.at_shape("cam_R_cw", {C, 3, 3}));
  EXPECT_NO_THROW(shard.at_shape("cam_t_cw", {C, 3}));
  EXPECT_NO_THROW(shard.at_shape("gravity", {C, 3}));
  EXPECT_EQ(shard.at("lengths").to_i64(), (std::vector<std::int64_t>{50, 50, 28}));
  EXPECT_EQ(shard.at("start_frame").to_i64(), (std::vector<std::int64_t>{1, 51, 101}));
  EXPECT_EQ(shard.at("sequence").to_strings(), (std::vector<std::string>{"a", "a", "a"}));

  // Recompute the world-frame sensors of motion a and compare clip 1 frame by frame.
  PosedSequence posed;
  pose_sequence(model(), a, posed);
  VirtualImus imus;
  synthesize_imus(posed, {}, imus);
  const auto acc_root = shard.f32("acc_root", {C, N, 6, 3});
  const auto ori_root = shard.f32("ori_root", {C, N, 6, 3, 3});
  const auto acc_cam = shard.f32("acc_camera", {C, N, 6, 3});
  const auto joints_root = shard.f32("joints_root", {C, N, 23, 3});
  const auto joints_cam = shard.f32("joints_camera", {C, N, 23, 3});
  const auto root_cam = shard.f32("root_camera", {C, N, 3});
  const auto r6d = shard.f32("rotations_r6d", {C, N, 24, 6});
  const auto kp = shard.f32("kp2d_raw", {C, N, 33, 3});
  const auto kp_norm = shard.f32("kp2d_normalised", {C, N, 33, 3});
  const auto vel = shard.f32("velocity_root", {C, N, 3});
  const auto vel_label = shard.f32("velocity_label", {C, N, 3});
  const auto contact = shard.f32("contact", {C, N, 2});
  const auto R_cw_all = shard.f32("cam_R_cw", {C, 3, 3});
  const auto t_cw_all = shard.f32("cam_t_cw", {C, 3});
  const int clip = 1;
  const Mat3f R_cw = Eigen::Map<const Mat3f>(R_cw_all.data() + clip * 9);
  const Vec3f t_cw = Eigen::Map<const Vec3f>(t_cw_all.data() + clip * 3);
  EXPECT_TRUE(math::is_rotation(R_cw, 1e-4f));
  for (int f = 0; f < N; ++f) {
    const int t = 51 + f;
    const Mat3f R_root = posed.global_rotations[t * 24];
    const std::size_t frame = static_cast<std::size_t>(clip) * N + f;
    for (int i = 0; i < 6; ++i) {
      const Vec3f a_root = Eigen::Map<const Vec3f>(acc_root.data() + (frame * 6 + i) * 3);
      EXPECT_LT((a_root - R_root.transpose() * imus.accelerations[t * 6 + i]).norm(), 1e-3f);
      const Vec3f a_cam = Eigen::Map<const Vec3f>(acc_cam.data() + (frame * 6 + i) * 3);
      EXPECT_LT((a_cam - R_cw * imus.accelerations[t * 6 + i]).norm(), 1e-3f);
      // A camera-independent invariant: R_CR^T a^c = a^r with R_CR = the root IMU in the camera frame.
      const Mat3f o_root = Eigen::Map<const Mat3f>(ori_root.data() + (frame * 6 + i) * 9);
      EXPECT_TRUE(o_root.isApprox(R_root.transpose() * imus.orientations[t * 6 + i], 1e-5f));
    }
    EXPECT_TRUE(Mat3f(Eigen::Map<const Mat3f>(ori_root.data() + (frame * 6 + 5) * 9)).isIdentity(1e-5f));
    const Vec3f* J = posed.joints.data() + t * 24;
    for (int j = 1; j < 24; ++j) {
      const Vec3f jr = Eigen::Map<const Vec3f>(joints_root.data() + (frame * 23 + j - 1) * 3);
      EXPECT_LT((jr - R_root.transpose() * (J[j] - J[0])).norm(), 1e-5f);
      const Vec3f jc = Eigen::Map<const Vec3f>(joints_cam.data() + (frame * 23 + j - 1) * 3);
      EXPECT_LT((jc - R_cw * (J[j] - J[0])).norm(), 1e-5f);
    }
    const Vec3f rc = Eigen::Map<const Vec3f>(root_cam.data() + frame * 3);
    EXPECT_LT((rc - (R_cw * J[0] + t_cw)).norm(), 1e-4f);
    EXPECT_GT(rc.z(), 2.9f);  // spec §6.7: the body stays in front of the camera
    const math::Vec6f root6 = Eigen::Map<const math::Vec6f>(r6d.data() + frame * 24 * 6);
    EXPECT_LT((root6 - math::matrix_to_r6d<float>(Mat3f::Identity())).norm(), 1e-5f);
    std::vector<Vec3f> raw(33), norm(33), expected(33);
    for (int n = 0; n < 33; ++n) {
      raw[n] = Eigen::Map<const Vec3f>(kp.data() + (frame * 33 + n) * 3);
      norm[n] = Eigen::Map<const Vec3f>(kp_norm.data() + (frame * 33 + n) * 3);
    }
    normalize_keypoints(raw, expected);
    for (int n = 0; n < 33; ++n) EXPECT_LT((norm[n] - expected[n]).norm(), 1e-6f);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(vel_label[frame * 3 + k], vel[frame * 3 + k] / 3.0f, 1e-6f);
    for (int k = 0; k < 2; ++k) EXPECT_TRUE(contact[frame * 2 + k] == 0.0f || contact[frame * 2 + k] == 1.0f);
  }
  // Padding of the short clip 2 is zero.
  for (int f = 28; f < N; ++f) EXPECT_EQ(acc_root[((2 * N + f) * 6) * 3], 0.0f);
}

// Physical law: the root moves forward at the walking speed, so the root-frame velocity label is
// mostly +Z (SMPL forward) with magnitude speed / 3.
TEST(SequenceLabels, RootVelocityOfAStraightWalkIsForwardAtItsSpeed) {
  WalkOptions w;
  w.frames = 240;
  w.turn_deg_per_s = 0.0f;
  w.speed_mps = 1.5f;
  PosedSequence posed;
  pose_sequence(model(), make_walking_motion(w), posed);
  SequenceLabels labels;
  sequence_labels(posed, ShardOptions{}, labels);
  EXPECT_EQ(labels.root_velocity.front(), Vec3f::Zero());
  EXPECT_EQ(labels.root_velocity.back(), Vec3f::Zero());
  double forward = 0.0;
  for (int t = 1; t < 239; ++t) forward += labels.root_velocity[t].z();
  EXPECT_NEAR(forward / 238, 1.5, 0.03);
  // Contact: a standing body is always in contact; first and last frames copy their neighbours.
  w.speed_mps = 0.0f;
  w.hip_swing_deg = w.knee_bend_deg = w.bob_m = 0.0f;
  pose_sequence(model(), make_walking_motion(w), posed);
  sequence_labels(posed, ShardOptions{}, labels);
  for (float c : labels.contact) EXPECT_EQ(c, 1.0f);
}

TEST(Mirror, TwiceIsIdentityAndSwapsSides) {
  const motion::Motion m = walk(30, 20.0f, "m");
  const motion::Motion once = mirror_motion(m);
  const motion::Motion twice = mirror_motion(once);
  for (std::size_t i = 0; i < m.local_rotations.size(); ++i) EXPECT_TRUE(twice.local_rotations[i].isApprox(m.local_rotations[i]));
  for (int t = 0; t < 30; ++t) {
    EXPECT_FLOAT_EQ(once.root_positions[t].x(), -m.root_positions[t].x());
    EXPECT_EQ(twice.root_positions[t], m.root_positions[t]);
  }
  // The mirrored left knee does what the right knee did.
  const Mat3f M = Vec3f(-1, 1, 1).asDiagonal();
  EXPECT_TRUE(once.frame_rotations(7)[4].isApprox(M * m.frame_rotations(7)[5] * M));
  EXPECT_EQ(mirrored_joint(0), 0);
  EXPECT_EQ(mirrored_joint(22), 23);
}

TEST(ShardOptions, RejectsInvalidValues) {
  ShardOptions o;
  o.clip_frames = 0;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.min_clip_frames = 500;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.contact_speed_mps = -1.0f;
  EXPECT_THROW(o.validate(), Error);
}

}  // namespace
}  // namespace robustcap::synth
