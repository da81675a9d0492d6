#pragma once
// A motion clip of the 24-joint body: what every reader produces and every consumer takes.
#include <string>
#include <vector>

#include "robustcap/body/skeleton.h"
#include "robustcap/math/rotation.h"

namespace robustcap::motion {

using math::Mat3f;
using math::Vec3f;

// Frames of 24 SMPL-joint local rotations (joint 0 = root orientation in the world) and the world
// position of the root joint (the pelvis joint, not SMPL's transl). The world is Y-up, metres.
struct Motion {
  double fps = 60.0;
  std::vector<Mat3f> local_rotations;  // frames * 24, frame-major
  std::vector<Vec3f> root_positions;   // frames
  std::vector<float> betas;            // shape coefficients the motion was captured with (may be empty)
  std::string gender = "neutral";
  std::string source;                  // file it was read from, for messages

  int frames() const noexcept { return static_cast<int>(root_positions.size()); }
  double duration_s() const noexcept { return frames() > 0 ? (frames() - 1) / fps : 0.0; }
  const Mat3f* frame_rotations(int frame) const noexcept { return local_rotations.data() + frame * body::kNumJoints; }
  Mat3f* frame_rotations(int frame) noexcept { return local_rotations.data() + frame * body::kNumJoints; }
  void resize(int n_frames) {
    local_rotations.resize(static_cast<std::size_t>(n_frames) * body::kNumJoints, Mat3f::Identity());
    root_positions.resize(static_cast<std::size_t>(n_frames), Vec3f::Zero());
  }
};

}  // namespace robustcap::motion
