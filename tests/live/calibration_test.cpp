// Calibration (spec §10.4, Eq. 3-6) on synthetic sensor streams with known mounting offsets.
#include "robustcap/live/calibration.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
#include "live/synthetic_imu_rig.h"

namespace robustcap::live {
namespace {

using ::testing::HasSubstr;
using testing::Rig;
using testing::angle_deg;
using testing::jitter;
using testing::kDeg;
using testing::random_rotation;

std::vector<RawImuFrame> hold(int n, const std::function<RawImuFrame()>& make) {
  std::vector<RawImuFrame> v;
  for (int k = 0; k < n; ++k) v.push_back(make());
  return v;
}

struct Calibrated {
  Calibration calibration;
  Rig rig;
};

Calibrated calibrate_rig(std::uint64_t seed, const CalibrationOptions& options, float noise_deg = 0.5f) {
  std::mt19937_64 rng(seed);
  Rig rig(rng);
  const int ref = options.reference_imu;
  // Step 1: sensor axes along the model's, i.e. model_R_sensor = R_MS.
  const auto model_hold = hold(options.samples, [&] { return rig.reference_frame(ref, model_R_sensor_axes_aligned(), rng, noise_deg); });
  // Step 2: sensor axes along the camera's: camera_R_sensor = R_SC^T, model_R_sensor = R_MC R_SC^T.
  const Mat3f model_R_sensor_cam = rig.camera_R_model().transpose() * sensor_R_camera_axes_aligned().transpose();
  const auto camera_hold = hold(options.samples, [&] { return rig.reference_frame(ref, model_R_sensor_cam, rng, noise_deg); });
  const auto bones = hold_pose_bone_orientations(options.pose);
  const auto pose_hold = hold(options.samples, [&] { return rig.frame(bones, rng, noise_deg, 0.02f); });
  const Mat3f R_MI = calibrate_model_frame(model_hold, options);
  const Mat3f R_CI = calibrate_camera_frame(camera_hold, options);
  return {calibrate_bones(R_MI, R_CI, pose_hold, options), rig};
}

TEST(HoldPose, NPoseLowersTheForearmsAndTPoseIsRest) {
  const auto t = hold_pose_bone_orientations(HoldPose::kTPose);
  for (const Mat3f& R : t) EXPECT_TRUE(R.isApprox(Mat3f::Identity()));
  const auto n = hold_pose_bone_orientations(HoldPose::kNPose);
  const int left = static_cast<int>(body::Imu::kLeftForearm), right = static_cast<int>(body::Imu::kRightForearm);
  // The left forearm's rest direction (+X, subject's left) points down; the right one's (-X) too.
  EXPECT_TRUE((n[left] * Vec3f::UnitX()).isApprox(-Vec3f::UnitY(), 1e-6f));
  EXPECT_TRUE((n[right] * -Vec3f::UnitX()).isApprox(-Vec3f::UnitY(), 1e-6f));
  EXPECT_TRUE(n[static_cast<int>(body::Imu::kHead)].isApprox(Mat3f::Identity()));
  HoldPose p;
  EXPECT_TRUE(parse_hold_pose("n-pose", p));
  EXPECT_EQ(p, HoldPose::kNPose);
  EXPECT_FALSE(parse_hold_pose("a-pose", p));
}

class RecoversOffsets : public ::testing::TestWithParam<std::tuple<HoldPose, int>> {};

TEST_P(RecoversOffsets, WithinOneDegree) {
  CalibrationOptions options;
  options.pose = std::get<0>(GetParam());
  options.reference_imu = std::get<1>(GetParam());
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const auto [c, rig] = calibrate_rig(seed, options);
    EXPECT_LT(angle_deg(c.model_R_inertial, rig.model_R_inertial), 1.0) << "seed " << seed;
    EXPECT_LT(angle_deg(c.camera_R_inertial, rig.camera_R_inertial), 1.0) << "seed " << seed;
    EXPECT_LT(angle_deg(c.camera_R_model(), rig.camera_R_model()), 1.0) << "seed " << seed;
    for (int i = 0; i < body::kNumImus; ++i) {
      EXPECT_LT(angle_deg(c.sensor_R_bone[i], rig.sensor_R_bone[i]), 1.0) << "seed " << seed << " imu " << i;
      // The residual is the sway of the hold: about sqrt(3) * 0.5 deg.
      EXPECT_GT(c.residual_deg[i], 0.3);
      EXPECT_LT(c.residual_deg[i], 1.5);
    }
    // Gravity: the model's down seen from the camera.
    EXPECT_TRUE(c.gravity_camera().isApprox(rig.camera_R_model() * Vec3f(0, -1, 0), 0.02f));
  }
}

INSTANTIATE_TEST_SUITE_P(Poses, RecoversOffsets,
                         ::testing::Values(std::make_tuple(HoldPose::kTPose, 0), std::make_tuple(HoldPose::kNPose, 0),
                                           std::make_tuple(HoldPose::kTPose, 5)));

TEST(Calibration, AppliedToAMovingBodyGivesCameraBoneOrientations) {
  CalibrationOptions options;
  auto [c, rig] = calibrate_rig(7, options, 0.2f);
  std::mt19937_64 rng(99);
  std::array<Mat3f, body::kNumImus> model_R_bone;
  for (auto& R : model_R_bone) R = random_rotation(rng);
  const RawImuFrame f = rig.frame(model_R_bone, rng, 0.0f, 0.0f);
  std::array<Mat3f, body::kNumImus> camera_R_bone;
  std::array<Vec3f, body::kNumImus> acc_camera;
  ASSERT_TRUE(c.apply(f, camera_R_bone, acc_camera).ok());
  for (int i = 0; i < body::kNumImus; ++i) {
    // Eq. 4 against the truth camera_R_model model_R_bone; errors of the three steps add up.
    EXPECT_LT(angle_deg(camera_R_bone[i], rig.camera_R_model() * model_R_bone[i]), 1.5) << i;
    EXPECT_TRUE(acc_camera[i].isApprox(c.camera_R_inertial * f.acc_inertial[i]));
  }
}

TEST(Calibration, AccelerationOffsetRemovesTheStillReading) {
  CalibrationOptions options;
  options.acc_offset = true;
  auto [c, rig] = calibrate_rig(11, options);
  std::mt19937_64 rng(5);
  const RawImuFrame f = rig.frame(hold_pose_bone_orientations(HoldPose::kTPose), rng, 0.0f, 0.0f);
  std::array<Mat3f, body::kNumImus> R;
  std::array<Vec3f, body::kNumImus> a;
  ASSERT_TRUE(c.apply(f, R, a).ok());
  for (int i = 0; i < body::kNumImus; ++i) {
    EXPECT_GT(rig.acc_bias_inertial[i].norm(), 0.01f);
    EXPECT_LT(a[i].norm(), 0.01f) << i;  // bias 0.2 m/s^2 gone, the mean of 120 noisy readings stays
  }
}

TEST(Calibration, MovingImuIsNamed) {
  CalibrationOptions options;
  std::mt19937_64 rng(3);
  Rig rig(rng);
  const auto bones = hold_pose_bone_orientations(HoldPose::kTPose);
  int k = 0;
  const int moving = static_cast<int>(body::Imu::kRightLowerLeg);
  const auto frames = hold(options.samples, [&] {
    auto b = bones;
    // The right lower leg swings 20 degrees during the hold.
    b[moving] = math::rotation_x(static_cast<float>(20.0 / kDeg * k++ / options.samples));
    return rig.frame(b, rng, 0.3f, 0.02f);
  });
  try {
    (void)calibrate_bones(rig.model_R_inertial, rig.camera_R_inertial, frames, options);
    FAIL() << "a moving IMU was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kValue);
    EXPECT_THAT(e.what(), HasSubstr("IMU 3 (right_lower_leg) moved"));
    EXPECT_THAT(e.what(), HasSubstr("hold still"));
    EXPECT_THAT(e.what(), ::testing::Not(HasSubstr("IMU 0")));
  }
}

TEST(Calibration, ShakingAccelerationIsRejected) {
  CalibrationOptions options;
  std::mt19937_64 rng(4);
  Rig rig(rng);
  const auto frames = hold(options.samples, [&] { return rig.frame(hold_pose_bone_orientations(HoldPose::kTPose), rng, 0.3f, 1.0f); });
  EXPECT_THROW(
      {
        try {
          (void)calibrate_bones(rig.model_R_inertial, rig.camera_R_inertial, frames, options);
        } catch (const Error& e) {
          EXPECT_THAT(e.what(), HasSubstr("acceleration variance"));
          throw;
        }
      },
      Error);
}

TEST(Calibration, MissingImuIsNamed) {
  CalibrationOptions options;
  std::mt19937_64 rng(5);
  Rig rig(rng);
  auto frames = hold(options.samples, [&] { return rig.frame(hold_pose_bone_orientations(HoldPose::kTPose), rng, 0.3f, 0.02f); });
  for (auto& f : frames) f.present[static_cast<int>(body::Imu::kHead)] = false;
  // IMU 1 drops 70 % of its packets: under min_samples.
  for (std::size_t k = 0; k < frames.size(); ++k)
    if (k % 10 < 7) frames[k].present[1] = false;
  try {
    (void)calibrate_bones(rig.model_R_inertial, rig.camera_R_inertial, frames, options);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kMissing);
    EXPECT_THAT(e.what(), HasSubstr("IMU 4 (head) sent 0 readings, expected at least 60"));
    EXPECT_THAT(e.what(), HasSubstr("IMU 1 (right_forearm) sent 36 readings"));
  }
  // A few lost packets are fine.
  for (auto& f : frames) f.present.fill(true);
  for (std::size_t k = 0; k < frames.size(); k += 5) frames[k].present[2] = false;
  EXPECT_NO_THROW((void)calibrate_bones(rig.model_R_inertial, rig.camera_R_inertial, frames, options));
}

TEST(Calibration, ReferenceHoldChecks) {
  CalibrationOptions options;
  std::mt19937_64 rng(6);
  Rig rig(rng);
  std::vector<RawImuFrame> short_hold(10);
  EXPECT_THROW((void)calibrate_model_frame(short_hold, options), Error);
  int k = 0;
  const auto turning = hold(options.samples, [&] {
    return rig.reference_frame(0, Mat3f(model_R_sensor_axes_aligned() * math::rotation_z(0.002f * k++)), rng, 0.1f);
  });
  try {
    (void)calibrate_camera_frame(turning, options);
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("camera-axes hold: IMU 0 (left_forearm) moved"));
  }
  options.reference_imu = 2;  // IMU 2 sent nothing
  const auto other = hold(options.samples, [&] { return rig.reference_frame(0, model_R_sensor_axes_aligned(), rng, 0.1f); });
  try {
    (void)calibrate_model_frame(other, options);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kMissing);
    EXPECT_THAT(e.what(), HasSubstr("IMU 2 (left_lower_leg) sent 0 readings"));
  }
}

TEST(Calibration, ApplyRejectsBadFramesWithoutWriting) {
  Calibration c;
  RawImuFrame f;
  for (int i = 0; i < body::kNumImus; ++i) {
    f.inertial_q_sensor[i] = Vec4f(1, 0, 0, 0);
    f.present[i] = true;
  }
  std::array<Mat3f, body::kNumImus> R;
  std::array<Vec3f, body::kNumImus> a;
  R.fill(Mat3f::Zero());
  RawImuFrame missing = f;
  missing.present[3] = false;
  Status s = c.apply(missing, R, a);
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.message()), HasSubstr("imu 3 (right_lower_leg)"));
  RawImuFrame nan = f;
  nan.acc_inertial[1].x() = std::nanf("");
  EXPECT_FALSE(c.apply(nan, R, a).ok());
  RawImuFrame scaled = f;
  scaled.inertial_q_sensor[0] = Vec4f(2, 0, 0, 0);
  s = c.apply(scaled, R, a);
  EXPECT_THAT(std::string(s.message()), HasSubstr("unit quaternion"));
  EXPECT_TRUE(R[0].isZero());
  EXPECT_TRUE(c.apply(f, R, a).ok());
  EXPECT_TRUE(R[0].isIdentity());
}

TEST(Calibration, OptionsValidate) {
  CalibrationOptions o;
  EXPECT_NO_THROW(o.validate());
  o.reference_imu = 6;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.min_samples = 200;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.stillness.max_acc_variance = 0;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.stillness.max_angular_spread_deg = std::nan("");
  EXPECT_THROW(o.validate(), Error);
}

class CalibrationFile : public ::testing::Test {
 protected:
  std::filesystem::path path_ = std::filesystem::temp_directory_path() /
                                ("robustcap_calib_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
                                 ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".json");
  void TearDown() override { std::filesystem::remove(path_); }
};

TEST_F(CalibrationFile, RoundTrip) {
  CalibrationOptions options;
  options.pose = HoldPose::kNPose;
  options.acc_offset = true;
  const Calibration c = calibrate_rig(21, options).calibration;
  save_calibration(path_, c);
  const Calibration d = load_calibration(path_);
  EXPECT_EQ(d.pose, HoldPose::kNPose);
  EXPECT_TRUE(d.subtract_acc_offset);
  EXPECT_EQ(d.model_R_inertial, c.model_R_inertial);
  EXPECT_EQ(d.camera_R_inertial, c.camera_R_inertial);
  for (int i = 0; i < body::kNumImus; ++i) {
    EXPECT_EQ(d.sensor_R_bone[i], c.sensor_R_bone[i]);  // floats survive JSON exactly
    EXPECT_EQ(d.acc_offset_camera[i], c.acc_offset_camera[i]);
    EXPECT_NEAR(d.residual_deg[i], c.residual_deg[i], 1e-6);
  }
}

TEST_F(CalibrationFile, MalformedFilesAreNamed) {
  const nlohmann::json good = calibration_to_json(Calibration{});
  const auto expect_error = [&](const std::function<void(nlohmann::json&)>& edit, const std::string& text) {
    nlohmann::json j = good;
    edit(j);
    std::ofstream(path_) << j.dump();
    try {
      (void)load_calibration(path_);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(path_.filename().string()));
      EXPECT_THAT(e.what(), HasSubstr(text));
    }
  };
  expect_error([](auto& j) { j["format"] = "other"; }, "format: expected \"robustcap-calibration\"");
  expect_error([](auto& j) { j["version"] = 2; }, "version: expected 1");
  expect_error([](auto& j) { j["pose"] = "a-pose"; }, "pose: expected");
  expect_error([](auto& j) { j.erase("camera_R_inertial"); }, "no key 'camera_R_inertial'");
  expect_error([](auto& j) { j["model_R_inertial"][0][0] = 2.0; }, "model_R_inertial: expected a rotation matrix");
  expect_error([](auto& j) { j["imus"].erase(5); }, "imus: expected 6 entries, got 5");
  expect_error([](auto& j) { j["imus"][2]["name"] = "head"; }, "imus[2].name: expected \"left_lower_leg\"");
  expect_error([](auto& j) { j["imus"][1]["sensor_R_bone"] = {{1, 0, 0}, {0, 1, 0}}; }, "imus[1].sensor_R_bone: expected 3x3");
  expect_error([](auto& j) { j["imus"][0]["acc_offset_camera"][1] = "x"; }, "expected a number");
  expect_error([](auto& j) { j["subtract_acc_offset"] = 1; }, "subtract_acc_offset: expected true or false");
  std::ofstream(path_) << "{ not json";
  EXPECT_THROW((void)load_calibration(path_), Error);
  EXPECT_THROW((void)load_calibration(path_.string() + ".absent"), Error);
}

}  // namespace
}  // namespace robustcap::live
