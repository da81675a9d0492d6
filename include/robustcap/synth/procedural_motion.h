#pragma once
// Procedural walking-like motions: deterministic test and benchmark input that needs no files.
//
// The walk is not meant to be biomechanically exact: it exercises every joint the synthesis touches
// (swinging legs and arms, bending knees and elbows, a bobbing, turning root) with smooth, analytic
// trajectories, so accelerations are well defined and 2D keypoints move across the image.
#include "robustcap/motion/motion.h"

namespace robustcap::synth {

using math::Mat3f;
using math::Vec3f;

struct WalkOptions {
  int frames = 600;                  // number of frames (>= 1)
  double fps = 60.0;                 // frame rate of the motion (> 0)
  float speed_mps = 1.2f;            // forward speed of the root along its heading
  float stride_hz = 0.9f;            // full gait cycles per second (left + right step)
  float turn_deg_per_s = 12.0f;      // constant heading rate: the path is a circle (0 = straight line)
  float hip_swing_deg = 25.0f;       // peak hip flexion/extension
  float knee_bend_deg = 45.0f;       // peak knee flexion during swing
  float arm_swing_deg = 20.0f;       // peak shoulder swing, opposite to the same-side leg
  float arm_down_deg = 70.0f;        // shoulders lowered from the T-pose by this much
  float elbow_bend_deg = 20.0f;      // constant elbow flexion plus half of it swinging
  float root_height_m = 0.95f;       // mean height of the root joint above the ground plane y = 0
  float bob_m = 0.02f;               // vertical bob amplitude (twice per gait cycle)
  // Throws robustcap::Error(kValue) naming the field: "WalkOptions.fps: expected > 0, got -1".
  void validate() const;
};

// Y-up world; the walk starts at the origin (x, z) heading along +Z.
motion::Motion make_walking_motion(const WalkOptions& options = {});

}  // namespace robustcap::synth
