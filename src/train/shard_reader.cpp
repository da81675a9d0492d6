// Converts the synth layer's training shards (.npz, docs/shards.md) into TrainingClips.
#include <algorithm>
#include <cmath>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"
#include "robustcap/train/training_clip.h"

namespace robustcap::train {
namespace {

namespace fs = std::filesystem;

// Frames [0, length) of clip c of a [C, F, width...] array flattened to floats.
std::vector<float> clip_rows(const std::vector<float>& all, std::int64_t c, std::int64_t frames_per_clip,
                             std::int64_t width, std::int64_t length) {
  const auto begin = all.begin() + (c * frames_per_clip) * width;
  return std::vector<float>(begin, begin + length * width);
}

}  // namespace

std::vector<TrainingClip> load_shard_clips(const fs::path& directory, float velocity_scale) {
  if (!fs::is_directory(directory))
    throw Error(ErrorKind::kIo, directory.string() + ": expected a directory of training shards");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(directory)) {
    const auto name = entry.path().filename().string();
    if (entry.is_regular_file() && name.rfind("shard_", 0) == 0 && entry.path().extension() == ".npz")
      files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw Error(ErrorKind::kMissing, directory.string() + ": expected shard_*.npz files, found none");

  std::vector<TrainingClip> clips;
  for (const auto& file : files) {
    const io::NpzFile npz = io::read_npz(file);
    const auto& lengths_array = npz.at_shape("lengths", {-1});
    const std::int64_t C = lengths_array.shape[0];
    const auto& acc = npz.at_shape("acc_root", {C, -1, kClipImus, 3});
    const std::int64_t F = acc.shape[1];
    if (const auto* vs = npz.find("velocity_scale")) {
      const double scale = vs->scalar("velocity_scale");
      if (std::abs(scale - velocity_scale) > 1e-6)
        throw Error(ErrorKind::kValue, file.string() + ": velocity_scale is " + std::to_string(scale) + ", expected " +
                                           std::to_string(velocity_scale));
    }
    const auto lengths = lengths_array.to_i64("lengths");
    const auto names = npz.at_shape("name", {C}).to_strings("name");
    const auto sequences = npz.at_shape("sequence", {C}).to_strings("sequence");
    const auto acc_root = npz.f32("acc_root", {C, F, kClipImus, 3});
    const auto ori_root = npz.f32("ori_root", {C, F, kClipImus, 3, 3});
    const auto joints_root = npz.f32("joints_root", {C, F, kClipJoints, 3});
    const auto velocity_root = npz.f32("velocity_root", {C, F, 3});
    const auto contact = npz.f32("contact", {C, F, 2});
    const auto r6d = npz.f32("rotations_r6d", {C, F, kClipRotations, 6});
    const auto acc_camera = npz.f32("acc_camera", {C, F, kClipImus, 3});
    const auto ori_camera = npz.f32("ori_camera", {C, F, kClipImus, 3, 3});
    const auto kp2d_raw = npz.f32("kp2d_raw", {C, F, kClipLandmarks, 3});
    const auto kp2d_norm = npz.f32("kp2d_normalised", {C, F, kClipLandmarks, 3});
    const auto joints_camera = npz.f32("joints_camera", {C, F, kClipJoints, 3});
    const auto root_camera = npz.f32("root_camera", {C, F, 3});
    for (std::int64_t c = 0; c < C; ++c) {
      const std::int64_t L = lengths[static_cast<std::size_t>(c)];
      if (L <= 0 || L > F)
        throw Error(ErrorKind::kValue, file.string() + ": lengths[" + std::to_string(c) + "] is " + std::to_string(L) +
                                           ", expected 1.." + std::to_string(F));
      TrainingClip clip;
      clip.name = names[static_cast<std::size_t>(c)];
      clip.sequence = sequences[static_cast<std::size_t>(c)];
      clip.frames = static_cast<int>(L);
      clip.acc_root = clip_rows(acc_root, c, F, kClipImus * 3, L);
      clip.ori_root = clip_rows(ori_root, c, F, kClipImus * 9, L);
      clip.joints_root = clip_rows(joints_root, c, F, kClipJoints * 3, L);
      clip.velocity_root = clip_rows(velocity_root, c, F, 3, L);
      clip.contact = clip_rows(contact, c, F, 2, L);
      clip.rotations_r6d = clip_rows(r6d, c, F, kClipRotations * 6, L);
      CameraView view;
      view.acc_camera = clip_rows(acc_camera, c, F, kClipImus * 3, L);
      view.ori_camera = clip_rows(ori_camera, c, F, kClipImus * 9, L);
      view.kp2d_raw = clip_rows(kp2d_raw, c, F, kClipLandmarks * 3, L);
      view.kp2d_normalised = clip_rows(kp2d_norm, c, F, kClipLandmarks * 3, L);
      view.joints_camera = clip_rows(joints_camera, c, F, kClipJoints * 3, L);
      view.root_camera = clip_rows(root_camera, c, F, 3, L);
      clip.views.push_back(std::move(view));
      clip.validate();
      clips.push_back(std::move(clip));
    }
  }
  return clips;
}

}  // namespace robustcap::train
