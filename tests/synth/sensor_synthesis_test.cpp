// The sensor file: camera-frame consistency with forward kinematics, the K^-1 convention, shapes
// and seed reproducibility.
#include "robustcap/synth/sensor_synthesis.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/synth/procedural_motion.h"
#include "synth/synth_test_util.h"

namespace robustcap::synth {
namespace {

const body::BodyModel& model() {
  static const body::BodyModel m = body::BodyModel::default_body();
  return m;
}

motion::Motion walk(int frames = 240) {
  WalkOptions w;
  w.frames = frames;
  w.speed_mps = 0.4f;
  w.turn_deg_per_s = 25.0f;
  return make_walking_motion(w);
}

TEST(SynthesizeSensors, EverythingIsInTheCameraFrame) {
  const motion::Motion m = walk();
  const Camera camera = testing::front_camera();
  SensorSynthesisOptions options;
  options.keypoint_noise_scale = 0.0f;
  options.write_first_tran = true;
  SensorSequence s;
  std::mt19937_64 rng(1);
  synthesize_sensors(model(), m, camera, {}, nullptr, options, rng, s);
  ASSERT_EQ(s.frames, 240);
  EXPECT_TRUE(s.gravity.isApprox(camera.camera_R_world * Vec3f(0, -1, 0)));
  PosedSequence posed;
  pose_sequence(model(), m, posed);
  VirtualImus imus;
  synthesize_imus(posed, {}, imus);
  std::vector<Mat3f> global_camera(24);
  std::vector<Vec3f> joints_camera(24), landmarks_camera(33);
  for (int t = 0; t < 240; ++t) {
    for (int i = 0; i < 6; ++i) {
      EXPECT_TRUE(s.imu_ori[t * 6 + i].isApprox(camera.camera_R_world * imus.orientations[t * 6 + i], 1e-5f));
      EXPECT_LT((s.imu_acc[t * 6 + i] - camera.camera_R_world * imus.accelerations[t * 6 + i]).norm(), 1e-3f);
    }
    EXPECT_LT((s.gt_tran[t] - camera.to_camera(m.root_positions[t])).norm(), 1e-5f);
    // FK of the camera-frame ground truth gives the camera-frame IMU orientations and landmarks.
    body::forward_kinematics(model(), std::span<const Mat3f>(s.gt_pose.data() + t * 24, 24), s.gt_tran[t],
                             global_camera, joints_camera);
    for (int i = 0; i < 6; ++i) {
      EXPECT_TRUE(global_camera[body::kImuJoint[i]].isApprox(s.imu_ori[t * 6 + i], 1e-5f)) << t << " " << i;
    }
    body::landmark_positions(model(), global_camera, joints_camera, landmarks_camera);
    for (int n = 0; n < 33; ++n) {
      // K^-1 convention: kp2d is the pixel projection K p / z mapped back through K^-1.
      const Vec3f uvw = camera.K * landmarks_camera[n];
      const Vec2f back = camera.pixel_to_plane(Vec2f(uvw.x() / uvw.z(), uvw.y() / uvw.z()));
      EXPECT_NEAR(s.kp2d[t * 33 + n].x(), back.x(), 1e-4f) << t << " " << n;
      EXPECT_NEAR(s.kp2d[t * 33 + n].y(), back.y(), 1e-4f) << t << " " << n;
    }
  }
  ASSERT_TRUE(s.first_tran.has_value());
  EXPECT_EQ(*s.first_tran, s.gt_tran[0]);
}

TEST(SensorNpz, HasTheContractShapes) {
  SensorSequence s;
  std::mt19937_64 rng(2);
  const auto episodes = parse_failure_episodes("occlude:right_arm:10-50,dark:60-70");
  synthesize_sensors(model(), walk(120), testing::front_camera(), episodes, nullptr, {}, rng, s);
  s.seed = 2;
  const io::NpzFile npz = to_sensor_npz(s);
  EXPECT_NO_THROW(npz.at_shape("imu_ori", {120, 6, 3, 3}));
  EXPECT_NO_THROW(npz.at_shape("imu_acc", {120, 6, 3}));
  EXPECT_NO_THROW(npz.at_shape("kp2d", {120, 33, 3}));
  EXPECT_NO_THROW(npz.at_shape("gravity", {3}));
  EXPECT_NO_THROW(npz.at_shape("gt_pose", {120, 24, 3, 3}));
  EXPECT_NO_THROW(npz.at_shape("gt_tran", {120, 3}));
  EXPECT_NO_THROW(npz.at_shape("cam_K", {3, 3}));
  EXPECT_NO_THROW(npz.at_shape("cam_R_cw", {3, 3}));
  EXPECT_NO_THROW(npz.at_shape("cam_t_cw", {3}));
  EXPECT_NO_THROW(npz.at_shape("image_size", {2}));
  EXPECT_NO_THROW(npz.at_shape("episode_table", {2, 4}));
  EXPECT_FALSE(npz.contains("first_tran"));
  EXPECT_DOUBLE_EQ(npz.at("fps").scalar(), 60.0);
  EXPECT_EQ(npz.at("seed").scalar(), 2.0);
  EXPECT_EQ(npz.at("episodes").to_strings(), (std::vector<std::string>{"occlude:right_arm:10-50", "dark:60-70"}));
  const auto table = npz.at("episode_table").to_i64();
  EXPECT_EQ(table, (std::vector<std::int64_t>{0, 3, 10, 50, 2, 2, 60, 70}));
  for (float c : npz.f32("kp2d", {120, 33, 3})) (void)c;
}

std::vector<char> file_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(SensorNpz, SameSeedGivesIdenticalFiles) {
  testing::ScratchDir dir("seed");
  const auto write = [&](std::uint64_t seed, const char* name) {
    std::mt19937_64 rng(seed);
    std::mt19937_64 camera_rng(seed);
    const motion::Motion m = walk(180);
    PosedSequence posed;
    pose_sequence(model(), m, posed);
    const Camera camera = random_camera({}, posed.joints, posed.joints[0], camera_rng);
    const auto episodes = preset_failure_episodes("heavy", m.frames(), m.fps, rng);
    SensorSequence s;
    synthesize_sensors(model(), m, camera, episodes, nullptr, {}, rng, s);
    s.seed = seed;
    io::write_npz(dir.path() / name, to_sensor_npz(s));
    return dir.path() / name;
  };
  const auto a = write(5, "a.npz");
  const auto b = write(5, "b.npz");
  const auto c = write(6, "c.npz");
  const io::NpzFile na = io::read_npz(a), nb = io::read_npz(b), nc = io::read_npz(c);
  ASSERT_EQ(na.entries().size(), nb.entries().size());
  for (std::size_t i = 0; i < na.entries().size(); ++i) {
    EXPECT_EQ(na.entries()[i].first, nb.entries()[i].first);
    EXPECT_EQ(io::serialize_npy(na.entries()[i].second), io::serialize_npy(nb.entries()[i].second))
        << na.entries()[i].first;
  }
  // The whole files too (io::write_npz stamps every entry with a fixed time).
  EXPECT_EQ(file_bytes(a), file_bytes(b));
  EXPECT_NE(na.at("kp2d").data, nc.at("kp2d").data);
}

TEST(SynthesizeSensors, RejectsEpisodesBeyondTheClipAndBadCameras) {
  SensorSequence s;
  std::mt19937_64 rng(1);
  const auto late = parse_failure_episodes("dark:100-130");
  EXPECT_THROW(synthesize_sensors(model(), walk(120), testing::front_camera(), late, nullptr, {}, rng, s), Error);
  Camera bad = testing::front_camera();
  bad.K(0, 0) = 0.0f;
  EXPECT_THROW(synthesize_sensors(model(), walk(120), bad, {}, nullptr, {}, rng, s), Error);
  SensorSynthesisOptions options;
  options.acceleration.smoothing = 0;
  EXPECT_THROW(synthesize_sensors(model(), walk(120), testing::front_camera(), {}, nullptr, options, rng, s), Error);
}

}  // namespace
}  // namespace robustcap::synth
