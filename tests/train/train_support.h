#pragma once
// Small training data for the trainer tests: procedural walks of the synth layer written as real
// training shards (synth::ShardWriter) into a temporary folder and read back by the trainer.
#include <atomic>
#include <filesystem>
#include <random>
#include <string>
#include <unistd.h>

#include "robustcap/body/body_model.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/shards.h"

namespace robustcap::train::testing {

// A fresh folder under the system temp directory, removed by the destructor.
class TempDir {
 public:
  explicit TempDir(const std::string& tag) {
    static std::atomic<int> counter{0};
    path_ = std::filesystem::temp_directory_path() /
            ("robustcap_train_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Writes shards of `walks` procedural walks ("walk_0", "walk_1", ...), each `frames` long and cut
// into clips of `clip_frames`, with varied speed, turn rate and stride.
inline void write_walk_shards(const std::filesystem::path& dir, int walks, int frames, int clip_frames) {
  synth::ShardOptions options;
  options.clip_frames = clip_frames;
  options.min_clip_frames = std::min(12, clip_frames);
  options.clips_per_shard = 8;
  options.seed = 7;
  synth::ShardWriter writer(dir, options);
  const auto body = body::BodyModel::default_body();
  std::mt19937_64 rng(11);
  for (int w = 0; w < walks; ++w) {
    synth::WalkOptions walk;
    walk.frames = frames;
    walk.speed_mps = 0.6f + 0.3f * static_cast<float>(w % 4);
    walk.turn_deg_per_s = -20.0f + 13.0f * static_cast<float>(w);
    walk.stride_hz = 0.7f + 0.1f * static_cast<float>(w % 3);
    auto motion = synth::make_walking_motion(walk);
    motion.source = "walk_" + std::to_string(w);
    writer.add_motion(body, motion, nullptr, false, rng);
  }
  writer.finish();
}

}  // namespace robustcap::train::testing
