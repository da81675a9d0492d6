#include "robustcap/synth/imu_noise.h"

#include <array>
#include <cmath>
#include <numbers>
#include <string>

#include "random.h"
#include "robustcap/base/error.h"
#include "robustcap/body/skeleton.h"

namespace robustcap::synth {
namespace {

using math::Vec3d;
constexpr double kDeg = std::numbers::pi / 180.0;

Vec3d normal3(std::mt19937_64& rng, double sd) {
  const double x = detail::normal01(rng), y = detail::normal01(rng), z = detail::normal01(rng);
  return Vec3d(x, y, z) * sd;
}

}  // namespace

void ImuNoiseOptions::validate() const {
  const auto check = [](const char* field, double v) {
    if (!(v >= 0) || !std::isfinite(v))
      throw Error(ErrorKind::kValue, std::string("ImuNoiseOptions.") + field + ": expected a finite value >= 0, got " +
                                         std::to_string(v));
  };
  check("orientation_offset_deg", orientation_offset_deg);
  check("heading_drift_deg_per_sqrt_s", heading_drift_deg_per_sqrt_s);
  check("orientation_white_deg", orientation_white_deg);
  check("acc_white_mps2", acc_white_mps2);
  check("acc_bias_mps2", acc_bias_mps2);
  check("acc_bias_walk_mps2_per_sqrt_s", acc_bias_walk_mps2_per_sqrt_s);
  check("gravity_mps2", gravity_mps2);
}

void apply_imu_noise(const ImuNoiseOptions& options, double fps, std::mt19937_64& rng, VirtualImus& imus) {
  options.validate();
  if (!(fps > 0)) throw Error(ErrorKind::kValue, "apply_imu_noise: expected fps > 0, got " + std::to_string(fps));
  constexpr int kImus = body::kNumImus;
  if (imus.orientations.size() != imus.accelerations.size() || imus.orientations.size() % kImus != 0)
    throw Error(ErrorKind::kShape, "apply_imu_noise: expected frames * 6 orientations and accelerations");
  const std::size_t frames = imus.orientations.size() / kImus;
  const Vec3d g(0.0, -options.gravity_mps2, 0.0);
  const double sqrt_dt = std::sqrt(1.0 / fps);

  std::array<math::Mat3d, kImus> offset;
  std::array<Vec3d, kImus> bias;
  std::array<double, kImus> heading_rad{};
  for (int i = 0; i < kImus; ++i) {
    offset[i] = math::axis_angle_to_matrix<double>(normal3(rng, options.orientation_offset_deg * kDeg));
    bias[i] = normal3(rng, options.acc_bias_mps2);
  }
  for (std::size_t t = 0; t < frames; ++t) {
    for (int i = 0; i < kImus; ++i) {
      const std::size_t k = t * kImus + static_cast<std::size_t>(i);
      heading_rad[i] += detail::normal01(rng) * options.heading_drift_deg_per_sqrt_s * kDeg * sqrt_dt;
      const math::Mat3d jitter = math::axis_angle_to_matrix<double>(normal3(rng, options.orientation_white_deg * kDeg));
      bias[i] += normal3(rng, options.acc_bias_walk_mps2_per_sqrt_s * sqrt_dt);
      const Vec3d noise = normal3(rng, options.acc_white_mps2);
      const math::Mat3d E = offset[i] * math::rotation_y<double>(heading_rad[i]) * jitter;
      const math::Mat3d O_true = imus.orientations[k].cast<double>();
      const math::Mat3d O_measured = E * O_true;
      const Vec3d a_true = imus.accelerations[k].cast<double>();
      const Vec3d a_measured = E * (a_true - g) + g + O_measured * bias[i] + noise;
      imus.orientations[k] = math::orthonormalize(O_measured).cast<float>();
      imus.accelerations[k] = a_measured.cast<float>();
    }
  }
}

}  // namespace robustcap::synth
