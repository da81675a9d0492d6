#pragma once
// The trainer's in-memory training data: one motion sequence with every quantity the six networks
// read as input or learn as label (spec §3.4, §7.2). No libtorch here; the trainer turns clips into
// tensors itself.
//
// Per frame t (T = frames), all float32, row-major, frame-major:
//   root-frame IMU data   acc_root [T,6,3] (m/s², gravity-free), ori_root [T,6,3,3]
//   labels (root frame)   joints_root [T,23,3] (joints 1..23 minus joint 0), velocity_root [T,3]
//                         (m/s, NOT divided by vel_scale), contact [T,2] (left, right foot in {0,1}),
//                         rotations_r6d [T,24,6] (6D of the root-frame global rotations, spec §2)
//   camera views          zero or more CameraView, each one virtual or real camera seeing the clip
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "robustcap/nn/method_constants.h"

namespace robustcap::train {

inline constexpr int kClipImus = nn::method::kImus;               // 6
inline constexpr int kClipJoints = nn::method::kPredictedJoints;  // 23: joints 1..23 (root-relative)
inline constexpr int kClipLandmarks = nn::method::kLandmarks;     // 33: MediaPipe Pose
inline constexpr int kClipRotations = nn::method::kPoseJoints;    // 24: 6D rotations of all 24 joints

// What one camera sees of a clip (rnn4 and rnn6 data, spec §6.7).
struct CameraView {
  std::vector<float> acc_camera;        // [T,6,3] a^c
  std::vector<float> ori_camera;        // [T,6,3,3] o^c
  std::vector<float> kp2d_raw;          // [T,33,3] z=1-plane x, y and confidence (rnn6 input)
  std::vector<float> kp2d_normalised;   // [T,33,3] spec §4.3 step 3 (rnn4 input)
  std::vector<float> joints_camera;     // [T,23,3] joints 1..23 minus joint 0, camera frame
  std::vector<float> root_camera;       // [T,3] root joint position in the camera frame (m)
};

struct TrainingClip {
  std::string name;      // sequence name (file stem, clip id); validation split is by sequence
  std::string sequence;  // the whole sequence this clip was cut from (held-out split key)
  int frames = 0;
  bool from_amass_like_source = true;  // rnn8 trains on AMASS-like (synthetic) clips only (spec §7.2)
  std::vector<float> acc_root;
  std::vector<float> ori_root;
  std::vector<float> joints_root;
  std::vector<float> velocity_root;
  std::vector<float> contact;
  std::vector<float> rotations_r6d;
  std::vector<CameraView> views;

  // Throws robustcap::Error(kShape) naming the clip and the field when a size is not frames * width.
  void validate() const;
};

struct TrainingSet {
  std::vector<TrainingClip> train;
  std::vector<TrainingClip> validation;
};

// Splits clips by their `sequence`: every clip whose sequence (or its file stem: "131_03" for
// "data/cmu/131_03.bvh") is in `held_out` goes to validation.
// Throws robustcap::Error(kValue) when a held-out name matches no clip or when either side is empty.
TrainingSet split_by_sequence(std::vector<TrainingClip> clips, const std::vector<std::string>& held_out);

// Reads every shard_*.npz of `directory` (the synth layer's training shards, docs/shards.md) in file
// name order and returns one TrainingClip per shard clip, cut to its `lengths` entry, with that
// clip's camera as its one view. Throws robustcap::Error naming the file and the array when a
// shard is missing an array, has the wrong shape or a velocity_scale other than `velocity_scale`,
// and kMissing when the directory holds no shard.
std::vector<TrainingClip> load_shard_clips(const std::filesystem::path& directory, float velocity_scale = nn::method::kVelocityScale);

}  // namespace robustcap::train
