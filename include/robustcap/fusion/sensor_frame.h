#pragma once
// One synchronised sensor frame and the one check of it. Every path that takes frames validates them
// here: the sensor-file reader (fusion::read_sensor_recording, frame by frame before the run),
// Estimator::step (each frame it is given) and the result reader and live packets (the rotation
// tolerance), so a frame is accepted or refused, and named, the same way everywhere.
#include <array>

#include "robustcap/base/status.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/math/filled.h"
#include "robustcap/math/rotation.h"

namespace robustcap::fusion {

using math::Mat3f;
using math::Vec3f;

// One synchronised frame, everything in the camera frame (OpenCV: x right, y down, z forward).
struct SensorFrame {
  // 33 MediaPipe Pose landmarks: x, y on the z = 1 plane (K^-1 applied to the pixels), and the
  // detector's visibility in [0, 1].
  std::array<std::array<float, 3>, body::kNumLandmarks> kp2d{};
  // Free accelerations (gravity removed), m/s^2, in IMU order (root IMU last).
  std::array<Vec3f, body::kNumImus> acc_camera = math::zero_vectors<body::kNumImus>();
  // camera_R_bone of the bone carrying each IMU.
  std::array<Mat3f, body::kNumImus> camera_R_bone = math::identity_matrices<body::kNumImus>();
};

// The tolerance of every rotation robustcap reads (sensor frames, result poses, live packets,
// calibration): a matrix is a rotation when the largest |(R^T R - I)_ij| and |det R - 1| are both at
// most this. float32 rotations a sender or file orthonormalised are within ~1e-6.
inline constexpr float kRotationTolerance = 1e-3f;

// How far a matrix is from a rotation, for the check and its messages.
struct RotationDeviation {
  float orthogonality = 0;  // max |(R^T R - I)_ij|; infinity when R has a NaN or inf
  float det = 1;            // det R
  bool within_tolerance() const noexcept;
};
RotationDeviation rotation_deviation(const Mat3f& R) noexcept;

// Checks a frame: every value finite, every camera_R_bone a rotation within kRotationTolerance,
// every landmark confidence in [0, 1]. The failure (ErrorKind::kValue) names the entry in the sensor
// file's vocabulary, with the frame when `frame_index` >= 0: "imu_ori frame 12 imu 5: expected a
// rotation matrix (|R^T R - I| and |det - 1| <= 0.001), got |R^T R - I| = 0.0201, det = 1.03",
// "imu_acc imu 3: expected finite values, got (0, inf, 0)", "kp2d landmark 4: expected a confidence
// in [0,1], got 1.5". Checks each IMU's imu_acc then imu_ori in IMU order, then the landmarks.
// Never allocates, never throws.
Status check_sensor_frame(const SensorFrame& frame, int frame_index = -1) noexcept;

}  // namespace robustcap::fusion
