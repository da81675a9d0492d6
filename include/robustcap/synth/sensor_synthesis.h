#pragma once
// A whole sensor sequence from a motion: six virtual IMUs and 33 2D keypoints in the frame of one
// camera, with ground truth, written as the sensor-file contract (docs/architecture.md).
#include <cstdint>
#include <optional>
#include <random>
#include <span>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/confidence_model.h"
#include "robustcap/synth/imu_synthesis.h"
#include "robustcap/synth/vision_failure.h"

namespace robustcap::synth {

struct SensorSynthesisOptions {
  AccelerationOptions acceleration;      // spec §6.1 smoothing
  float keypoint_noise_scale = 0.003f;   // lambda_conf of supplementary Eq. 2 (sd = lambda (1 - c))
  ConfidenceModelOptions confidence;     // parametric confidences (used when no bank is given)
  VisionFailureOptions vision;           // how the failure episodes act
  bool write_first_tran = false;         // write first_tran (frame-0 root, camera frame)
  void validate() const;
};

// Everything in the camera frame (OpenCV), frame-major.
struct SensorSequence {
  int frames = 0;
  double fps = 60.0;
  std::vector<Mat3f> imu_ori;    // frames * 6: camera_R_bone
  std::vector<Vec3f> imu_acc;    // frames * 6: free acceleration, m/s^2
  std::vector<Vec3f> kp2d;       // frames * 33: (x, y) on the z = 1 plane, confidence
  Vec3f gravity = Vec3f(0.0f, 1.0f, 0.0f);  // camera_R_world (0, -1, 0)
  std::vector<Mat3f> gt_pose;    // frames * 24 local rotations, joint 0 = camera_R_root
  std::vector<Vec3f> gt_tran;    // frames: root joint position, camera frame
  std::optional<Vec3f> first_tran;
  Camera camera;
  std::vector<FailureEpisode> episodes;
  std::uint64_t seed = 0;
};

// Synthesises the sequence. Draws from `rng` in a fixed order (confidences, keypoint noise, failure
// effects), so the same seed gives the same arrays. Throws robustcap::Error for invalid options,
// cameras or episodes that do not fit the motion.
void synthesize_sensors(const body::BodyModel& model, const motion::Motion& motion, const Camera& camera,
                        std::span<const FailureEpisode> episodes, const ConfidenceBank* bank,
                        const SensorSynthesisOptions& options, std::mt19937_64& rng, SensorSequence& out);

// The sensor file: imu_ori [T,6,3,3], imu_acc [T,6,3], kp2d [T,33,3], gravity [3], fps, first_frame (true unless
// first_tran is written),
// optional first_tran [3], gt_pose [T,24,3,3], gt_tran [T,3] (f4), plus cam_K [3,3], cam_R_cw [3,3],
// cam_t_cw [3], image_size [2] i4 (width, height), seed i8, episodes [E] strings
// ("occlude:left_arm:120-200") and episode_table [E,4] i4 (kind, part, first_frame, end_frame).
io::NpzFile to_sensor_npz(const SensorSequence& sequence);

// The camera-frame view of world quantities: camera_R_world R, camera_R_world p + camera_t_world.
// Rotates the root rotation of a frame's local rotations into the camera frame.
void local_rotations_to_camera(const Camera& camera, std::span<const Mat3f> local_world, std::span<Mat3f> local_camera);

}  // namespace robustcap::synth
