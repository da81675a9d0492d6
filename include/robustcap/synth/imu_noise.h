#pragma once
// Sensor errors of real MEMS IMUs applied to virtual ones (training augmentation).
//
// A real IMU reports its orientation from its own fusion filter and its free acceleration as that
// orientation applied to the measured specific force, minus gravity. So per sensor i and frame t,
// with the true bone orientation O (world_R_bone) and free acceleration a (world frame):
//   orientation error  E = E_offset * E_drift(t) * E_white(t): a constant random rotation (mounting
//                      and calibration error, sd `orientation_offset_deg` per axis), a heading
//                      (about world vertical) random walk (`heading_drift_deg_per_sqrt_s`) and white
//                      jitter (`orientation_white_deg` per axis);
//   measured           O' = E O
//                      a' = E (a - g) + g + O' b(t) + n(t),  g = (0, -9.81, 0) m/s^2,
// so an orientation error leaks gravity into the free acceleration (|g| sin(angle) per tilt) as
// it does on a real sensor; b(t) is an accelerometer bias in the sensor frame, constant (sd
// `acc_bias_mps2` per axis) plus a random walk (`acc_bias_walk_mps2_per_sqrt_s`); n(t) is white
// noise (sd `acc_white_mps2` per axis). Defaults are those of consumer IMUs (Movella DOT, SlimeVR
// trackers with a BMI160/ICM-42688 class sensor): about 1 degree of static error, a few tenths of a
// degree of jitter and 0.05 m/s^2 of bias.
#include <random>

#include "robustcap/synth/imu_synthesis.h"

namespace robustcap::synth {

struct ImuNoiseOptions {
  double orientation_offset_deg = 1.0;          // sd per axis of the constant orientation error
  double heading_drift_deg_per_sqrt_s = 0.3;    // heading random walk
  double orientation_white_deg = 0.3;           // sd per axis of the per-frame jitter
  double acc_white_mps2 = 0.05;                 // sd per axis of the white accelerometer noise
  double acc_bias_mps2 = 0.05;                  // sd per axis of the constant bias (sensor frame)
  double acc_bias_walk_mps2_per_sqrt_s = 0.005;  // bias random walk
  double gravity_mps2 = 9.81;
  // Throws robustcap::Error(kValue) naming the field for a negative or non-finite value.
  void validate() const;
};

// Replaces `imus` (world frame, frames * 6, at `fps`) by what the six sensors would report. Draws
// from `rng` in a fixed order (per sensor: offset, bias; then per frame and sensor: drift, jitter,
// bias walk, noise), so the same seed gives the same errors.
void apply_imu_noise(const ImuNoiseOptions& options, double fps, std::mt19937_64& rng, VirtualImus& imus);

}  // namespace robustcap::synth
