#pragma once
// Synthetic raw IMU readings of a rig with known (hidden) calibration: the IMUs' inertial frame
// relative to the body model and the camera, and each IMU's mounting on its bone. Shared by the
// calibration library tests and the `robustcap calibrate` end-to-end test.
#include <array>
#include <numbers>
#include <random>

#include "robustcap/live/calibration.h"

namespace robustcap::live::testing {

inline constexpr double kDeg = 180.0 / std::numbers::pi;

inline Mat3f random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<float> n(0.0f, 1.0f);
  Vec4f q(n(rng), n(rng), n(rng), n(rng));
  return math::quaternion_to_matrix(Vec4f(q.normalized()));
}

// A small random rotation of about `sd_deg` degrees per axis (sensor noise and body sway).
inline Mat3f jitter(std::mt19937_64& rng, float sd_deg) {
  std::normal_distribution<float> n(0.0f, sd_deg / static_cast<float>(kDeg));
  return math::axis_angle_to_matrix(Vec3f(n(rng), n(rng), n(rng)));
}

inline double angle_deg(const Mat3f& a, const Mat3f& b) { return math::rotation_angle_between(a, b) * kDeg; }

// The hidden truth of a rig: the IMUs' inertial frame relative to the model and the camera, and how
// each IMU sits on its bone.
struct Rig {
  Mat3f model_R_inertial, camera_R_inertial;
  std::array<Mat3f, body::kNumImus> sensor_R_bone;
  std::array<Vec3f, body::kNumImus> acc_bias_inertial;  // a constant still reading (Eq. 5)
  explicit Rig(std::mt19937_64& rng) {
    model_R_inertial = random_rotation(rng);
    camera_R_inertial = random_rotation(rng);
    std::normal_distribution<float> n(0.0f, 0.2f);
    for (int i = 0; i < body::kNumImus; ++i) {
      sensor_R_bone[i] = random_rotation(rng);
      acc_bias_inertial[i] = Vec3f(n(rng), n(rng), n(rng));
    }
  }
  // A reading of all IMUs given each bone's model_R_bone.
  RawImuFrame frame(const std::array<Mat3f, body::kNumImus>& model_R_bone, std::mt19937_64& rng, float noise_deg,
                    float acc_noise) const {
    RawImuFrame f;
    std::normal_distribution<float> n(0.0f, acc_noise);
    for (int i = 0; i < body::kNumImus; ++i) {
      const Mat3f inertial_R_sensor =
          model_R_inertial.transpose() * model_R_bone[i] * jitter(rng, noise_deg) * sensor_R_bone[i].transpose();
      f.inertial_q_sensor[i] = math::matrix_to_quaternion(inertial_R_sensor);
      f.acc_inertial[i] = acc_bias_inertial[i] + Vec3f(n(rng), n(rng), n(rng));
      f.present[i] = true;
    }
    return f;
  }
  // The reference IMU held with its sensor frame at model_R_sensor (steps 1 and 2); the others idle.
  RawImuFrame reference_frame(int imu, const Mat3f& model_R_sensor, std::mt19937_64& rng, float noise_deg) const {
    RawImuFrame f;
    f.inertial_q_sensor[imu] =
        math::matrix_to_quaternion(Mat3f(model_R_inertial.transpose() * model_R_sensor * jitter(rng, noise_deg)));
    f.present[imu] = true;
    return f;
  }
  Mat3f camera_R_model() const { return camera_R_inertial * model_R_inertial.transpose(); }
};

}  // namespace robustcap::live::testing
