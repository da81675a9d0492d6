#include "robustcap/fusion/sensor_frame.h"

#include <cmath>
#include <cstdio>
#include <limits>

namespace robustcap::fusion {
namespace {

// "imu_ori frame 12 imu 5" or, without a frame, "imu_ori imu 5".
struct Where {
  std::array<char, 64> text{};
  Where(const char* array, int frame_index, const char* entry, int index) noexcept {
    if (frame_index >= 0)
      std::snprintf(text.data(), text.size(), "%s frame %d %s %d", array, frame_index, entry, index);
    else
      std::snprintf(text.data(), text.size(), "%s %s %d", array, entry, index);
  }
  const char* c_str() const noexcept { return text.data(); }
};

}  // namespace

bool RotationDeviation::within_tolerance() const noexcept {
  return orthogonality <= kRotationTolerance && std::abs(det - 1.0f) <= kRotationTolerance;
}

RotationDeviation rotation_deviation(const Mat3f& R) noexcept {
  if (!R.allFinite()) return {std::numeric_limits<float>::infinity(), R.determinant()};
  return {(R.transpose() * R - Mat3f::Identity()).cwiseAbs().maxCoeff(), R.determinant()};
}

Status check_sensor_frame(const SensorFrame& frame, int frame_index) noexcept {
  for (int i = 0; i < body::kNumImus; ++i) {
    const Vec3f& a = frame.acc_camera[i];
    if (!a.allFinite())
      return Status::failure(ErrorKind::kValue, "%s: expected finite values, got (%g, %g, %g)",
                             Where("imu_acc", frame_index, "imu", i).c_str(), double(a[0]), double(a[1]), double(a[2]));
    const Mat3f& R = frame.camera_R_bone[i];
    if (!R.allFinite())
      return Status::failure(ErrorKind::kValue, "%s: expected finite values, got a NaN or inf",
                             Where("imu_ori", frame_index, "imu", i).c_str());
    if (const RotationDeviation d = rotation_deviation(R); !d.within_tolerance())
      return Status::failure(ErrorKind::kValue,
                             "%s: expected a rotation matrix (|R^T R - I| and |det - 1| <= %g), got |R^T R - I| = %g, "
                             "det = %g",
                             Where("imu_ori", frame_index, "imu", i).c_str(), double(kRotationTolerance),
                             double(d.orthogonality), double(d.det));
  }
  for (int n = 0; n < body::kNumLandmarks; ++n) {
    const auto& k = frame.kp2d[n];
    if (!std::isfinite(k[0]) || !std::isfinite(k[1]) || !std::isfinite(k[2]))
      return Status::failure(ErrorKind::kValue, "%s: expected finite values, got (%g, %g, %g)",
                             Where("kp2d", frame_index, "landmark", n).c_str(), double(k[0]), double(k[1]), double(k[2]));
    if (k[2] < 0.0f || k[2] > 1.0f)
      return Status::failure(ErrorKind::kValue, "%s: expected a confidence in [0,1], got %g",
                             Where("kp2d", frame_index, "landmark", n).c_str(), double(k[2]));
  }
  return {};
}

}  // namespace robustcap::fusion
