#pragma once
// Live calibration (spec §10.4, supplementary Eq. 3-6): from raw IMU readings (sensor orientation in
// the IMUs' shared inertial frame, free acceleration in that frame) to what the estimator takes
// (camera_R_bone and camera-frame accelerations).
//
// Frames: S = one sensor, I = the IMUs' shared inertial frame, M = the body model (SMPL: Y up,
// +X = subject's left, +Z = forward), C = the camera (OpenCV), B = the bone carrying an IMU.
// The three steps, each a still hold of `CalibrationOptions::samples` readings (quaternion mean of
// spec §2):
//   1. the reference IMU held with its axes along the model's (sensor x = forward, y = left, z = up):
//      model_R_inertial = R_MS inertial_R_sensor^T;
//   2. the reference IMU held with its axes along the camera's (sensor x = camera up, y = right,
//      z = forward): camera_R_inertial = (inertial_R_sensor R_SC)^T;
//   3. every IMU worn, the subject holding a known pose (T-pose or N-pose): per IMU (Eq. 3)
//      sensor_R_bone = inertial_R_sensor^T inertial_R_model model_R_bone(pose), and optionally the
//      still acceleration as a per-IMU offset (Eq. 5).
// Per frame (Eq. 4): camera_R_bone = camera_R_inertial inertial_R_sensor sensor_R_bone,
// acc_camera = camera_R_inertial acc_inertial (- offset). Camera extrinsic (Eq. 6):
// camera_R_model = camera_R_inertial model_R_inertial^T.
#include <array>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

#include <nlohmann/json_fwd.hpp>

#include "robustcap/base/status.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/math/filled.h"
#include "robustcap/math/rotation.h"

namespace robustcap::live {

using math::Mat3f;
using math::Vec3f;
using math::Vec4f;

// The pose held during the bone step. Its bone orientations come from the built-in body's rest
// frame: the SMPL rest pose is the T-pose (every model_R_bone = I); the N-pose lowers both arms to
// the sides (shoulders turned 90 degrees about the model's forward axis Z), so the forearm IMUs'
// bones are rotated by -90 (left) and +90 (right) degrees about Z and every other bone is I.
enum class HoldPose : std::uint8_t { kTPose, kNPose };
std::string_view to_string(HoldPose pose) noexcept;  // "t-pose", "n-pose"
bool parse_hold_pose(std::string_view text, HoldPose& pose) noexcept;
// model_R_bone of the bone carrying each IMU (IMU order of skeleton.h) in `pose`.
std::array<Mat3f, body::kNumImus> hold_pose_bone_orientations(HoldPose pose);

// R_MS of spec §10.4 step 1 (model x = sensor y, model y = sensor z, model z = sensor x) and R_SC of
// step 2 (sensor x = camera up = -camera y, sensor y = camera x, sensor z = camera z).
Mat3f model_R_sensor_axes_aligned();
Mat3f sensor_R_camera_axes_aligned();

// One reading of all six IMUs, as a sensor reports it (before calibration).

struct RawImuFrame {
  // (Eigen's default constructor leaves values unset, so `{}` would not zero these: fill explicitly.)
  std::array<Vec4f, body::kNumImus> inertial_q_sensor = math::filled<body::kNumImus>(Vec4f(1.0f, 0.0f, 0.0f, 0.0f));  // unit quaternion (w, x, y, z), sensor -> inertial
  std::array<Vec3f, body::kNumImus> acc_inertial = math::zero_vectors<body::kNumImus>();  // free acceleration (gravity removed), m/s^2
  std::array<bool, body::kNumImus> present{};             // false: this IMU sent nothing for this tick
};

struct StillnessOptions {
  // Largest geodesic angle of any reading from the hold's mean orientation, degrees. A worn IMU of a
  // person standing still sways by about 1 degree; 3 rejects a slow turn of the limb.
  double max_angular_spread_deg = 3.0;
  // Largest variance of the free acceleration (sum over the three axes), (m/s^2)^2. Standing still
  // gives < 0.01 on consumer IMUs; walking gives > 1.
  double max_acc_variance = 0.05;
  // Throws robustcap::Error(kValue) naming the field for non-positive or non-finite values.
  void validate() const;
};

struct CalibrationOptions {
  int reference_imu = 0;         // the IMU held for steps 1 and 2 (the authors used their IMU 0)
  int samples = 120;             // readings averaged per hold (2 s at 60 Hz, as the authors)
  int min_samples = 60;          // readings each IMU must contribute (dropped packets are tolerated)
  HoldPose pose = HoldPose::kTPose;  // the still pose of step 3
  bool acc_offset = false;       // subtract the still acceleration per IMU (Eq. 5; the authors did not)
  StillnessOptions stillness;    // when a hold counts as still
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

// Summary of one IMU over one hold.
struct HoldStats {
  int samples = 0;                             // readings with the IMU present
  Mat3f inertial_R_sensor = Mat3f::Identity(); // from the quaternion mean
  double angular_spread_deg = 0;               // max angle of a reading from the mean
  double angular_rms_deg = 0;                  // RMS angle of the readings from the mean (the residual)
  Vec3f mean_acc_inertial = Vec3f::Zero();     // m/s^2
  double acc_variance = 0;                     // (m/s^2)^2, summed over the axes
};
// Summarises IMU `imu` over `frames` (readings where it is absent are skipped).
HoldStats summarize_hold(std::span<const RawImuFrame> frames, int imu);

// The whole calibration: what the server needs to turn raw readings into estimator input.
struct Calibration {
  Mat3f model_R_inertial = Mat3f::Identity();   // R_MI
  Mat3f camera_R_inertial = Mat3f::Identity();  // R_CI
  std::array<Mat3f, body::kNumImus> sensor_R_bone = math::identity_matrices<body::kNumImus>();  // R_SB per IMU
  std::array<Vec3f, body::kNumImus> acc_offset_camera = math::zero_vectors<body::kNumImus>();  // Eq. 5 offsets, camera frame, m/s^2
  bool subtract_acc_offset = false;            // whether apply() subtracts acc_offset_camera
  HoldPose pose = HoldPose::kTPose;            // the pose the bone step used
  std::array<double, body::kNumImus> residual_deg{};  // RMS angle of each IMU's bone hold from its mean

  Calibration() { sensor_R_bone.fill(Mat3f::Identity()); }
  // Eq. 6: camera_R_model = camera_R_inertial model_R_inertial^T.
  Mat3f camera_R_model() const { return camera_R_inertial * model_R_inertial.transpose(); }
  // The model's "down" in the camera frame, camera_R_model (0, -1, 0) (what the estimator wants).
  Vec3f gravity_camera() const { return camera_R_model() * Vec3f(0.0f, -1.0f, 0.0f); }
  // Eq. 4 for one frame. Fails (without writing) when an IMU is absent, a quaternion is not unit
  // within 1e-2 or a value is not finite, naming the IMU. Never allocates or throws.
  Status apply(const RawImuFrame& frame, std::array<Mat3f, body::kNumImus>& camera_R_bone,
               std::array<Vec3f, body::kNumImus>& acc_camera) const noexcept;
};

// Step 1 and 2 from the reference IMU's hold. Throw robustcap::Error(kValue) when the IMU was not
// held still or (kMissing) sent fewer than min_samples readings, naming the step and the numbers.
Mat3f calibrate_model_frame(std::span<const RawImuFrame> frames, const CalibrationOptions& options);
Mat3f calibrate_camera_frame(std::span<const RawImuFrame> frames, const CalibrationOptions& options);
// Step 3 (Eq. 3, 5) given steps 1 and 2. Checks every IMU: one that is missing or moving is named in
// one message listing every failing IMU.
Calibration calibrate_bones(const Mat3f& model_R_inertial, const Mat3f& camera_R_inertial,
                            std::span<const RawImuFrame> frames, const CalibrationOptions& options);

// JSON file: {"format": "robustcap-calibration", "version": 1, "pose": "t-pose",
//   "model_R_inertial": 3x3, "camera_R_inertial": 3x3, "subtract_acc_offset": false,
//   "imus": [{"name": "left_forearm", "sensor_R_bone": 3x3, "acc_offset_camera": [3],
//             "residual_deg": r}, ... six, IMU order]}
nlohmann::json calibration_to_json(const Calibration& calibration);
// Throws robustcap::Error naming `source` and the key ("calib.json: imus[2].sensor_R_bone: expected
// a rotation matrix, got det 0.5").
Calibration calibration_from_json(const nlohmann::json& json, std::string_view source);
void save_calibration(const std::filesystem::path& path, const Calibration& calibration);
Calibration load_calibration(const std::filesystem::path& path);

}  // namespace robustcap::live
