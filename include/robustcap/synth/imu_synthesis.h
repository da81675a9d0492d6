#pragma once
// Virtual IMUs from a motion (spec §6.1, §6.2): orientations are global joint rotations, free
// accelerations are second differences of the IMU sites' world positions.
#include <span>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/motion/motion.h"

namespace robustcap::synth {

using math::Mat3f;
using math::Vec3f;

struct AccelerationOptions {
  // Smoothing factor n of spec §6.1: acc[t] = (p[t-n] + p[t+n] - 2 p[t]) fps^2 / n^2. The authors'
  // preprocessing code calls it with its default 2 (the supplementary says 4, as TransPose).
  int smoothing = 2;
  // Throws robustcap::Error(kValue): "AccelerationOptions.smoothing: expected >= 1, got 0".
  void validate() const;
};

// Spec §6.1 for `sites` trajectories stored frame-major (positions[t * sites + s], metres) at `fps`:
// the smoothing-n formula for n <= t <= T-1-n, the n = 1 formula for the other interior frames, and
// acc = 0 at the first and last frame (all zero when T < 3). `acc` has the size of `positions`.
void synthesize_acceleration(std::span<const Vec3f> positions, int sites, double fps, int smoothing,
                             std::span<Vec3f> acc);

// Forward kinematics of every frame of a motion, with the body sites the synthesis needs. World frame.
struct PosedSequence {
  int frames = 0;
  double fps = 60.0;
  std::vector<Mat3f> global_rotations;  // frames * 24: world_R_joint
  std::vector<Vec3f> joints;            // frames * 24: joint positions (joint 0 = root position)
  std::vector<Vec3f> imu_positions;     // frames * 6: IMU sites (spec §1.7), IMU order of skeleton.h
  std::vector<Vec3f> landmarks;         // frames * 33: sync_mp3d landmark sites (spec §1.8)
};
// Resizes `out` and fills it. Throws robustcap::Error(kShape) when the motion's arrays disagree.
void pose_sequence(const body::BodyModel& model, const motion::Motion& motion, PosedSequence& out);

// World-frame virtual IMUs, frame-major, IMU order of skeleton.h (root IMU last).
struct VirtualImus {
  std::vector<Mat3f> orientations;   // frames * 6: world_R_bone of joint kImuJoint[i] (spec §6.2)
  std::vector<Vec3f> accelerations;  // frames * 6: free acceleration, m/s^2, no gravity (spec §6.1)
};
void synthesize_imus(const PosedSequence& posed, const AccelerationOptions& options, VirtualImus& out);

}  // namespace robustcap::synth
