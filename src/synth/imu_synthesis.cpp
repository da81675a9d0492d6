#include "robustcap/synth/imu_synthesis.h"

#include <string>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::synth {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;

void AccelerationOptions::validate() const {
  if (smoothing < 1) {
    throw Error(ErrorKind::kValue, "AccelerationOptions.smoothing: expected >= 1, got " + std::to_string(smoothing));
  }
}

void synthesize_acceleration(std::span<const Vec3f> positions, int sites, double fps, int smoothing,
                             std::span<Vec3f> acc) {
  const int frames = sites > 0 ? static_cast<int>(positions.size()) / sites : 0;
  const auto at = [sites](int t, int s) { return static_cast<std::size_t>(t) * sites + s; };
  // fps^2 generalises the authors' 3600 = 60^2; float arithmetic as the original.
  const float scale_1 = static_cast<float>(fps * fps);
  const float scale_n = static_cast<float>(fps * fps / (static_cast<double>(smoothing) * smoothing));
  for (int t = 0; t < frames; ++t) {
    for (int s = 0; s < sites; ++s) {
      Vec3f& a = acc[at(t, s)];
      if (t == 0 || t == frames - 1) {
        a.setZero();
      } else if (t >= smoothing && t <= frames - 1 - smoothing) {
        a = (positions[at(t - smoothing, s)] + positions[at(t + smoothing, s)] - 2.0f * positions[at(t, s)]) * scale_n;
      } else {
        a = (positions[at(t - 1, s)] + positions[at(t + 1, s)] - 2.0f * positions[at(t, s)]) * scale_1;
      }
    }
  }
}

void pose_sequence(const body::BodyModel& model, const motion::Motion& motion, PosedSequence& out) {
  const int frames = motion.frames();
  if (motion.local_rotations.size() != static_cast<std::size_t>(frames) * kNumJoints) {
    throw Error(ErrorKind::kShape, motion.source + ": local_rotations has " +
                                       std::to_string(motion.local_rotations.size()) + " matrices, expected " +
                                       std::to_string(frames) + " frames x 24");
  }
  out.frames = frames;
  out.fps = motion.fps;
  out.global_rotations.resize(static_cast<std::size_t>(frames) * kNumJoints);
  out.joints.resize(static_cast<std::size_t>(frames) * kNumJoints);
  out.imu_positions.resize(static_cast<std::size_t>(frames) * kNumImus);
  out.landmarks.resize(static_cast<std::size_t>(frames) * kNumLandmarks);
  for (int t = 0; t < frames; ++t) {
    std::span<const Mat3f> local(motion.frame_rotations(t), kNumJoints);
    std::span<Mat3f> global(out.global_rotations.data() + static_cast<std::size_t>(t) * kNumJoints, kNumJoints);
    std::span<Vec3f> joints(out.joints.data() + static_cast<std::size_t>(t) * kNumJoints, kNumJoints);
    body::forward_kinematics(model, local, motion.root_positions[t], global, joints);
    body::imu_positions(model, global, joints,
                        std::span<Vec3f>(out.imu_positions.data() + static_cast<std::size_t>(t) * kNumImus, kNumImus));
    body::landmark_positions(
        model, global, joints,
        std::span<Vec3f>(out.landmarks.data() + static_cast<std::size_t>(t) * kNumLandmarks, kNumLandmarks));
  }
}

void synthesize_imus(const PosedSequence& posed, const AccelerationOptions& options, VirtualImus& out) {
  options.validate();
  const std::size_t n = static_cast<std::size_t>(posed.frames) * kNumImus;
  out.orientations.resize(n);
  out.accelerations.resize(n);
  for (int t = 0; t < posed.frames; ++t) {
    for (int i = 0; i < kNumImus; ++i) {
      out.orientations[static_cast<std::size_t>(t) * kNumImus + i] =
          posed.global_rotations[static_cast<std::size_t>(t) * kNumJoints + body::kImuJoint[i]];
    }
  }
  synthesize_acceleration(posed.imu_positions, kNumImus, posed.fps, options.smoothing, out.accelerations);
}

}  // namespace robustcap::synth
