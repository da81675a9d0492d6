#pragma once
// Training shards: clips of synthetic inputs and labels for every network (spec §7.2), one .npz per
// shard, layout in docs/shards.md.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/confidence_model.h"
#include "robustcap/synth/imu_synthesis.h"

namespace robustcap::synth {

struct ShardOptions {
  int clip_frames = 200;              // frames per clip (spec §7.1, supplementary A.3)
  int clips_per_shard = 256;          // clips per .npz (one training batch by default)
  int min_clip_frames = 12;           // a sequence's last, shorter clip is kept when at least this long
  std::uint64_t seed = 0;             // seeds every random camera and keypoint draw
  bool mirror = false;                // also add each motion mirrored left-right (mirror.h)
  float contact_speed_mps = 0.25f;    // foot speed below this is a contact (spec §7.4)
  float velocity_scale = 3.0f;        // root velocity label divisor (spec §4.4 vel_scale)
  float keypoint_noise_scale = 0.003f;  // lambda_conf of supplementary Eq. 2
  AccelerationOptions acceleration;   // spec §6.1 smoothing
  RandomCameraOptions camera;         // spec §6.7 random camera (yaw +-180 as rnn4 by default)
  ConfidenceModelOptions confidence;  // confidences when no bank is given
  double expected_fps = 60.0;         // motions at another rate are skipped (the networks run at 60 fps)
  void validate() const;
};

// Labels of one whole sequence in the world frame, computed before it is cut into clips.
struct SequenceLabels {
  std::vector<Vec3f> root_velocity;  // frames: world_R_root^T v in m/s, v = (p[t+1] - p[t-1]) fps / 2
  std::vector<float> contact;        // frames * 2 (left foot joint 10, right foot joint 11), 0 or 1
};
// Root velocity zero at the first and last frame; contact of the first/last frame copies its neighbour.
void sequence_labels(const PosedSequence& posed, const ShardOptions& options, SequenceLabels& out);

// Accumulates clips and writes them as shard_00000.npz, shard_00001.npz, ... into a folder.
class ShardWriter {
 public:
  // Creates `directory` if needed. Throws robustcap::Error(kIo) when it cannot.
  ShardWriter(std::filesystem::path directory, const ShardOptions& options);
  // Cuts one motion (trimmed by its first and last frame, spec §7.1) into clips, each with a fresh
  // random camera, and buffers them; full shards are written immediately. Returns the clip count.
  int add_motion(const body::BodyModel& model, const motion::Motion& motion, const ConfidenceBank* bank,
                 bool mirrored, std::mt19937_64& rng);
  // Writes the last, partial shard. Returns the number of shard files written in total.
  int finish();
  int clips() const noexcept { return total_clips_; }

 private:
  void flush();
  struct Pending;  // the buffered clips, column by column (shards.cpp)
  std::filesystem::path directory_;
  ShardOptions options_;
  std::unique_ptr<Pending> pending_;
  int total_clips_ = 0;
  int shards_written_ = 0;

 public:
  ~ShardWriter();
  ShardWriter(const ShardWriter&) = delete;
  ShardWriter& operator=(const ShardWriter&) = delete;
};

struct DatasetProgress {
  int files_done = 0;
  int files_total = 0;
  int clips = 0;
  int skipped = 0;
};
// Reads each file with `load` (files it throws robustcap::Error for are skipped and reported through
// `on_skip`), builds the shards and returns the final progress. `on_progress` runs after each file.
DatasetProgress build_dataset(std::span<const std::filesystem::path> files,
                              const std::function<motion::Motion(const std::filesystem::path&)>& load,
                              const body::BodyModel& model, const ConfidenceBank* bank,
                              const std::filesystem::path& output_directory, const ShardOptions& options,
                              const std::function<void(const DatasetProgress&)>& on_progress,
                              const std::function<void(const std::filesystem::path&, const std::string&)>& on_skip);

}  // namespace robustcap::synth
