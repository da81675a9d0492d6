// Writers and readers of the body's motion: BVH round trip, AMASS round trip, the NumPy AMASS
// fixtures, malformed AMASS archives, and resampling.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/amass.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"

namespace robustcap::motion {
namespace {

const std::string kData = ROBUSTCAP_TEST_DATA_DIR "/motion/";
const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";

std::filesystem::path temp_path(const std::string& name) {
  return std::filesystem::temp_directory_path() / ("robustcap_motion_" + std::to_string(::getpid()) + "_" + name);
}

std::vector<Vec3f> joints_of(const Motion& m, const body::BodyModel& body) {
  std::vector<Vec3f> joints(m.local_rotations.size());
  std::vector<Mat3f> global(body::kNumJoints);
  for (int f = 0; f < m.frames(); ++f) {
    body::forward_kinematics(body, std::span(m.frame_rotations(f), body::kNumJoints), m.root_positions[f], global,
                             std::span(joints.data() + f * body::kNumJoints, body::kNumJoints));
  }
  return joints;
}

Motion walk(const body::BodyModel& body) { return load_motion(kCmu + "02_01.bvh", body); }

TEST(BodyBvh, WrittenBvhReadsBackToTheSameMotion) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Motion m = walk(body);
  const auto path = temp_path("walk.bvh");
  save_motion(path, m, body);
  LoadReport report;
  const Motion back = load_motion(path, body, {}, &report);
  std::filesystem::remove(path);
  EXPECT_EQ(report.flavour, "smpl");
  EXPECT_NE(report.unit.find("metres"), std::string::npos);
  ASSERT_EQ(back.frames(), m.frames());
  EXPECT_NEAR(back.fps, m.fps, 1e-6);
  double worst_rad = 0, worst_m = 0;
  for (std::size_t i = 0; i < m.local_rotations.size(); ++i) {
    worst_rad = std::max(worst_rad, static_cast<double>(math::rotation_angle_between(m.local_rotations[i], back.local_rotations[i])));
  }
  for (int f = 0; f < m.frames(); ++f) worst_m = std::max(worst_m, static_cast<double>((m.root_positions[f] - back.root_positions[f]).norm()));
  EXPECT_LT(worst_rad, 1e-4);
  EXPECT_LT(worst_m, 1e-5);
}

TEST(BodyBvh, DeclaresSmplNamesOrdersAndBones) {
  const body::BodyModel body = body::BodyModel::default_body();
  Motion m;
  m.fps = 30;
  m.resize(2);
  const io::BvhFile f = body_motion_to_bvh(m, body);
  ASSERT_EQ(f.joints.size(), 24u);
  EXPECT_EQ(f.joints[0].name, "pelvis");
  EXPECT_EQ(f.joints[0].channels.size(), 6u);
  for (const io::BvhJoint& j : f.joints) {
    math::EulerOrder order;
    ASSERT_TRUE(j.rotation_order(order));
    EXPECT_EQ(order, math::EulerOrder::kZXY);
    if (j.parent >= 0) {
      int body_index = -1;
      for (int k = 0; k < body::kNumJoints; ++k) body_index = body::joint_name(k) == j.name ? k : body_index;
      ASSERT_GE(body_index, 0);
      EXPECT_TRUE(j.offset.isApprox(body.bones()[body_index].cast<double>(), 1e-7)) << j.name;
      EXPECT_EQ(f.joints[j.parent].name, body::joint_name(body::kParents[body_index]));
    }
  }
  EXPECT_DOUBLE_EQ(f.frame_time_s, 1.0 / 30);
}

TEST(Amass, WrittenFileReadsBackToTheSameJointPositions) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Motion m = walk(body);
  const auto path = temp_path("walk.npz");
  save_motion(path, m, body);
  const io::NpzFile npz = io::read_npz(path);
  EXPECT_EQ(npz.at("poses").shape_text(), "[" + std::to_string(m.frames()) + ",72]");
  EXPECT_EQ(npz.at("trans").shape_text(), "[" + std::to_string(m.frames()) + ",3]");
  EXPECT_DOUBLE_EQ(npz.at("mocap_framerate").scalar(), m.fps);
  const Motion back = load_motion(path, body);
  std::filesystem::remove(path);
  ASSERT_EQ(back.frames(), m.frames());
  const auto a = joints_of(m, body), b = joints_of(back, body);
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, static_cast<double>((a[i] - b[i]).norm()));
  EXPECT_LT(worst, 1e-5);
  // Z-up on disk: the walker's height above the floor is the file's z, not y.
  const std::vector<float> trans = npz.f32("trans", {-1, 3});
  EXPECT_GT(std::abs(trans[2] + body.pelvis_offset().y()), 0.5);       // pelvis height lives in z
}

class AmassFixture : public ::testing::TestWithParam<const char*> {};

TEST_P(AmassFixture, MatchesTheScriptsForwardKinematics) {
  const body::BodyModel body = body::BodyModel::default_body();
  const io::NpzFile npz = io::read_npz(kData + GetParam());
  const Motion m = motion_from_amass(npz, body);
  EXPECT_DOUBLE_EQ(m.fps, 120.0);
  EXPECT_EQ(m.gender, "female");
  EXPECT_EQ(m.betas.size(), 10u);
  const std::vector<double> expected = npz.at_shape("expected_joints", {m.frames(), 24, 3}).to_f64();
  const auto joints = joints_of(m, body);
  double worst = 0;
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const Vec3d e(expected[3 * i], expected[3 * i + 1], expected[3 * i + 2]);
    worst = std::max(worst, (joints[i].cast<double>() - e).norm());
  }
  EXPECT_LT(worst, 2e-5);  // float32 FK of a 24-joint chain
}

INSTANTIATE_TEST_SUITE_P(BothRateKeys, AmassFixture,
                         ::testing::Values("amass_smplh_framerate.npz", "amass_smpl_frame_rate.npz"));

void expect_amass_error(const io::NpzFile& npz, ErrorKind kind, const std::string& phrase) {
  try {
    motion_from_amass(npz, body::BodyModel::default_body());
    FAIL() << "accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    EXPECT_NE(std::string(e.what()).find(phrase), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.npz"), std::string::npos) << e.what();
  }
}

TEST(Amass, MalformedArchivesAreNamed) {
  const std::vector<float> poses(3 * 70, 0.1f), trans(3 * 3, 0.0f);
  io::NpzFile wrong_width("bad.npz");
  wrong_width.set("poses", io::NpyArray::from_f32({3, 70}, poses));
  wrong_width.set("trans", io::NpyArray::from_f32({3, 3}, trans));
  wrong_width.set("mocap_framerate", io::NpyArray::scalar_f64(60));
  expect_amass_error(wrong_width, ErrorKind::kShape, "expected [T,156] or [T,72]");

  const std::vector<float> poses72(3 * 72, 0.1f);
  io::NpzFile no_rate("bad.npz");
  no_rate.set("poses", io::NpyArray::from_f32({3, 72}, poses72));
  no_rate.set("trans", io::NpyArray::from_f32({3, 3}, trans));
  expect_amass_error(no_rate, ErrorKind::kMissing, "mocap_frame_rate");

  io::NpzFile zero_rate = no_rate;
  zero_rate.set("mocap_frame_rate", io::NpyArray::scalar_f64(0));
  expect_amass_error(zero_rate, ErrorKind::kValue, "frame rate > 0");

  io::NpzFile short_trans = no_rate;
  short_trans.set("mocap_framerate", io::NpyArray::scalar_f64(60));
  short_trans.set("trans", io::NpyArray::from_f32({2, 3}, std::vector<float>(6, 0.0f)));
  try {
    motion_from_amass(short_trans, body::BodyModel::default_body());
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape) << e.what();
  }

  io::NpzFile nan_pose = short_trans;
  nan_pose.set("trans", io::NpyArray::from_f32({3, 3}, trans));
  std::vector<float> bad = poses72;
  bad[5] = std::nanf("");
  nan_pose.set("poses", io::NpyArray::from_f32({3, 72}, bad));
  expect_amass_error(nan_pose, ErrorKind::kValue, "non-finite");
}

TEST(Resample, KeepsDurationAndTrajectoriesAtSharedTimes) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Motion m = walk(body);  // 120 fps
  ASSERT_NEAR(m.fps, 120.0, 0.01);
  const auto source_joints = joints_of(m, body);
  for (double target : {60.0, 50.0}) {
    SCOPED_TRACE(target);
    const Motion r = resample(m, target);
    EXPECT_NEAR(r.duration_s(), m.duration_s(), 0.5 / target + 1e-9);
    const auto joints = joints_of(r, body);
    // Shared time stamps: k / target == i / source.
    const int step_out = target == 60.0 ? 1 : 5;
    const int step_in = target == 60.0 ? 2 : 12;
    double worst = 0;
    int shared = 0;
    for (int k = 0, i = 0; k < r.frames() && i < m.frames(); k += step_out, i += step_in, ++shared) {
      for (int j = 0; j < body::kNumJoints; ++j) {
        worst = std::max(worst, static_cast<double>((joints[k * 24 + j] - source_joints[i * 24 + j]).norm()));
      }
    }
    EXPECT_GT(shared, 20);
    EXPECT_LT(worst, 1e-3);
  }
}

TEST(Resample, InterpolatesBetweenFrames) {
  // Constant angular velocity about Y and a linear root: the 2.5x upsampled clip must be exact.
  Motion m;
  m.fps = 10;
  m.resize(5);
  for (int f = 0; f < 5; ++f) {
    m.frame_rotations(f)[3] = math::rotation_y(0.2f * f);
    m.root_positions[f] = Vec3f(0.1f * f, 1, -0.3f * f);
  }
  const Motion r = resample(m, 25);
  ASSERT_EQ(r.frames(), 11);
  EXPECT_NEAR(r.duration_s(), 0.4, 1e-12);
  for (int k = 0; k < r.frames(); ++k) {
    const float t = k / 25.0f * 10.0f;  // source frames
    EXPECT_LT(math::rotation_angle_between(r.frame_rotations(k)[3], math::rotation_y(0.2f * t)), 1e-5f);
    EXPECT_TRUE(r.root_positions[k].isApprox(Vec3f(0.1f * t, 1, -0.3f * t), 1e-5f));
  }
  EXPECT_THROW(resample(m, 0), Error);
}

TEST(MotionFile, UnknownExtensionsAreUsageErrors) {
  const body::BodyModel body = body::BodyModel::default_body();
  try {
    load_motion("clip.fbx", body);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kUsage);
    EXPECT_NE(std::string(e.what()).find(".fbx"), std::string::npos);
  }
  Motion m;
  m.resize(1);
  EXPECT_THROW(save_motion(temp_path("x.txt"), m, body), Error);
}

}  // namespace
}  // namespace robustcap::motion
