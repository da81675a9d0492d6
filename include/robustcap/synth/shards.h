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

#include "robustcap/base/method_rates.h"
#include "robustcap/body/body_model.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/confidence_model.h"
#include "robustcap/synth/imu_noise.h"
#include "robustcap/synth/imu_synthesis.h"
#include "robustcap/synth/vision_failure.h"

namespace robustcap::synth {

// How one motion is turned into more training data (each has a test that it does what it says).
// Pass 0 of every motion is always clean (no time warp, no IMU errors, no vision failures), so the
// clean distribution the estimator is compared on is always in the data; passes 1 .. copies-1 draw
// the augmentations below. Each pass also gets its own cameras, confidences and keypoint noise.
struct AugmentOptions {
  int copies = 1;                   // passes over every motion (>= 1)
  double speed_min = 1.0;           // time warp of passes >= 1: speed drawn log-uniformly in [min, max]
  double speed_max = 1.0;           //   (0.8-1.25: the same path 0.8x to 1.25x as fast)
  bool imu_noise = false;           // passes >= 1: real-IMU errors on the virtual IMUs (imu_noise.h)
  ImuNoiseOptions imu;
  double vision_failure_share = 0;  // passes >= 1: share of clips with detector failures (half light, half heavy)
  VisionFailureOptions vision;      // how those failures act (vision_failure.h)
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

struct ShardOptions {
  int clip_frames = 200;              // frames per clip (spec §7.1, supplementary A.3)
  int clips_per_shard = 256;          // clips per .npz (one training batch by default)
  int min_clip_frames = 12;           // a sequence's last, shorter clip is kept when at least this long
  std::uint64_t seed = 0;             // seeds every random camera and keypoint draw
  bool mirror = false;                // also add each motion mirrored left-right (mirror.h)
  float contact_speed_mps = 0.25f;    // foot speed below this is a contact (spec §7.4)
  float velocity_scale = method::kVelocityScale;  // root velocity label divisor (spec §4.4 vel_scale, 3)
  float keypoint_noise_scale = 0.003f;  // lambda_conf of supplementary Eq. 2
  AccelerationOptions acceleration;   // spec §6.1 smoothing
  RandomCameraOptions camera;         // spec §6.7 random camera (yaw +-180 as rnn4 by default)
  ConfidenceModelOptions confidence;  // confidences when no bank is given
  double expected_fps = method::kNetworkFps;  // motions at another rate are skipped (the networks run at 60 fps)
  AugmentOptions augment;             // more data from each motion
  void validate() const;
};

// Labels of one whole sequence in the world frame, computed before it is cut into clips.
struct SequenceLabels {
  std::vector<Vec3f> root_velocity;  // frames: world_R_root^T v in m/s, v = (p[t+1] - p[t-1]) fps / 2
  std::vector<float> contact;        // frames * 2 (left foot joint 10, right foot joint 11), 0 or 1
};
// Root velocity zero at the first and last frame; contact of the first/last frame copies its neighbour.
void sequence_labels(const PosedSequence& posed, const ShardOptions& options, SequenceLabels& out);

// The clips of one motion pass, column by column, ready for a ShardWriter (shards.cpp).
struct ClipBatch;
struct ClipBatchDeleter {
  void operator()(ClipBatch* batch) const noexcept;
};
using ClipBatchPtr = std::unique_ptr<ClipBatch, ClipBatchDeleter>;

// Cuts one motion (trimmed by its first and last frame, spec §7.1) into clips, each with a fresh
// random camera, confidences and keypoint noise; with `augment`, also options.augment's IMU errors
// and detector failures. `motion` is already time-warped by `speed` (recorded with `pass` in the
// shard). Thread-safe: uses only its arguments.
ClipBatchPtr make_clips(const body::BodyModel& model, const motion::Motion& motion, const ConfidenceBank* bank,
                        bool mirrored, int pass, double speed, const ShardOptions& options, bool augment,
                        std::mt19937_64& rng);
int clip_count(const ClipBatch& batch) noexcept;

// Accumulates clips and writes them as shard_00000.npz, shard_00001.npz, ... into a folder.
class ShardWriter {
 public:
  // Creates `directory` if needed. Throws robustcap::Error(kIo) when it cannot.
  ShardWriter(std::filesystem::path directory, const ShardOptions& options);
  // make_clips without augmentation, then add(). Returns the clip count.
  int add_motion(const body::BodyModel& model, const motion::Motion& motion, const ConfidenceBank* bank,
                 bool mirrored, std::mt19937_64& rng);
  // Buffers the clips; full shards are written immediately.
  void add(ClipBatch& batch);
  // Writes the last, partial shard. Returns the number of shard files written in total.
  int finish();
  int clips() const noexcept { return total_clips_; }
  std::int64_t frames() const noexcept { return total_frames_; }

 private:
  void flush();
  std::filesystem::path directory_;
  ShardOptions options_;
  ClipBatchPtr pending_;
  int total_clips_ = 0;
  std::int64_t total_frames_ = 0;
  int shards_written_ = 0;

 public:
  ~ShardWriter();
  ShardWriter(const ShardWriter&) = delete;
  ShardWriter& operator=(const ShardWriter&) = delete;
};

// A motion as the dataset reader gives it: the body's motion (any rate) and what the reader said.
struct LoadedMotion {
  motion::Motion motion;
  std::string flavour;                // skeleton flavour or "smpl-amass"
  std::vector<std::string> warnings;  // what was off in the file but read anyway
};

struct DatasetProgress {
  int files_done = 0;
  int files_total = 0;
  int clips = 0;
  int skipped = 0;
  std::int64_t frames = 0;            // clip frames written (all passes, mirrored copies)
  std::int64_t source_frames = 0;     // frames of the motions read, at 60 fps (one pass, unmirrored)
  int warnings = 0;
  std::vector<std::pair<std::string, int>> flavours;  // motions read per flavour
  int shards = 0;                     // written so far (all of them once done)
};

struct DatasetCallbacks {
  std::function<void(const DatasetProgress&)> on_progress;                          // after each file
  std::function<void(const std::filesystem::path&, const std::string&)> on_skip;    // file, one-line reason
  std::function<void(const std::filesystem::path&, const std::string&)> on_warning;  // file, warning
};

// Reads each file with `load` on `threads` worker threads (0 = all cores; files it throws
// robustcap::Error for are skipped and reported, never abort the build), resamples to 60 fps, runs
// every augmentation pass and writes the shards in file order as they fill, so memory stays bounded
// (at most 2 x threads files in flight) whatever the corpus size. The output does not depend on the
// thread count: each file's draws are seeded by options.seed and the file name.
DatasetProgress build_dataset(std::span<const std::filesystem::path> files,
                              const std::function<LoadedMotion(const std::filesystem::path&)>& load,
                              const body::BodyModel& model, const ConfidenceBank* bank,
                              const std::filesystem::path& output_directory, const ShardOptions& options,
                              const DatasetCallbacks& callbacks, int threads = 0);

}  // namespace robustcap::synth
