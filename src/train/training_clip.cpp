// Size checks of the trainer's clips, the held-out split and the per-net sample builder.
#include "robustcap/train/training_clip.h"

#include <algorithm>
#include <filesystem>
#include <set>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/train/trainer.h"

namespace robustcap::train {
namespace {

void check_size(const std::string& clip, const char* field, std::size_t got, int frames, int width) {
  const std::size_t expected = static_cast<std::size_t>(frames) * static_cast<std::size_t>(width);
  if (got != expected) {
    throw Error(ErrorKind::kShape, "clip '" + clip + "': " + field + " has " + std::to_string(got) +
                                       " values, expected " + std::to_string(frames) + " x " +
                                       std::to_string(width) + " = " + std::to_string(expected));
  }
}

void append_rows(std::vector<float>& out, const std::vector<float>& src, int t, int width) {
  out.insert(out.end(), src.begin() + static_cast<std::ptrdiff_t>(t) * width,
             src.begin() + static_cast<std::ptrdiff_t>(t + 1) * width);
}

}  // namespace

void TrainingClip::validate() const {
  if (frames <= 0) throw Error(ErrorKind::kShape, "clip '" + name + "': expected frames > 0, got " + std::to_string(frames));
  check_size(name, "acc_root", acc_root.size(), frames, kClipImus * 3);
  check_size(name, "ori_root", ori_root.size(), frames, kClipImus * 9);
  check_size(name, "joints_root", joints_root.size(), frames, kClipJoints * 3);
  check_size(name, "velocity_root", velocity_root.size(), frames, 3);
  check_size(name, "contact", contact.size(), frames, 2);
  check_size(name, "rotations_r6d", rotations_r6d.size(), frames, kClipRotations * 6);
  for (std::size_t v = 0; v < views.size(); ++v) {
    const auto& view = views[v];
    const std::string label = name + " view " + std::to_string(v);
    check_size(label, "acc_camera", view.acc_camera.size(), frames, kClipImus * 3);
    check_size(label, "ori_camera", view.ori_camera.size(), frames, kClipImus * 9);
    check_size(label, "kp2d_raw", view.kp2d_raw.size(), frames, kClipLandmarks * 3);
    check_size(label, "kp2d_normalised", view.kp2d_normalised.size(), frames, kClipLandmarks * 3);
    check_size(label, "joints_camera", view.joints_camera.size(), frames, kClipJoints * 3);
    check_size(label, "root_camera", view.root_camera.size(), frames, 3);
  }
}

TrainingSet split_by_sequence(std::vector<TrainingClip> clips, const std::vector<std::string>& held_out) {
  const std::set<std::string> held(held_out.begin(), held_out.end());
  std::set<std::string> matched;
  TrainingSet set;
  for (auto& clip : clips) {
    // Shards name a sequence by its source path; a held-out name matches the path or its stem.
    const std::string stem = std::filesystem::path(clip.sequence).stem().string();
    const std::string key = held.count(clip.sequence) ? clip.sequence : stem;
    if (held.count(key)) {
      matched.insert(key);
      set.validation.push_back(std::move(clip));
    } else {
      set.train.push_back(std::move(clip));
    }
  }
  for (const auto& name : held) {
    if (!matched.count(name))
      throw Error(ErrorKind::kValue, "validation split: held-out sequence '" + name + "' matches no clip");
  }
  if (set.train.empty()) throw Error(ErrorKind::kValue, "validation split: expected training clips, got none");
  if (set.validation.empty())
    throw Error(ErrorKind::kValue, "validation split: expected held-out clips, got none");
  return set;
}

std::vector<Sample> make_samples(const NetRecipe& recipe, const std::vector<TrainingClip>& clips) {
  std::vector<Sample> samples;
  constexpr int kAcc = kClipImus * 3;
  constexpr int kOri = kClipImus * 9;
  constexpr int kJoints = kClipJoints * 3;
  constexpr int kLandmarks = kClipLandmarks * 3;
  for (const auto& clip : clips) {
    clip.validate();
    const int T = clip.frames;
    if (recipe.source == Source::kCameraViews) {
      for (const auto& view : clip.views) {
        Sample s;
        s.frames = T;
        s.inputs.reserve(static_cast<std::size_t>(T) * recipe.input_size);
        s.labels.reserve(static_cast<std::size_t>(T) * recipe.output_size);
        for (int t = 0; t < T; ++t) {
          append_rows(s.inputs, view.acc_camera, t, kAcc);
          append_rows(s.inputs, view.ori_camera, t, kOri);
          if (recipe.net == Net::kRnn4) {
            append_rows(s.inputs, view.kp2d_normalised, t, kLandmarks);
            append_rows(s.labels, view.joints_camera, t, kJoints);
          } else {  // rnn6: raw keypoints and GT camera-frame root-relative joints -> root position
            append_rows(s.inputs, view.kp2d_raw, t, kLandmarks);
            append_rows(s.inputs, view.joints_camera, t, kJoints);
            append_rows(s.labels, view.root_camera, t, 3);
          }
        }
        samples.push_back(std::move(s));
      }
      continue;
    }
    if (recipe.source == Source::kAmassOnly && !clip.from_amass_like_source) continue;
    Sample s;
    s.frames = T;
    s.inputs.reserve(static_cast<std::size_t>(T) * recipe.input_size);
    s.labels.reserve(static_cast<std::size_t>(T) * recipe.output_size);
    for (int t = 0; t < T; ++t) {
      append_rows(s.inputs, clip.acc_root, t, kAcc);
      append_rows(s.inputs, clip.ori_root, t, kOri);
      // rnn3/rnn7/rnn8 read the GT root-frame joints where inference feeds RNN-P1's / fused joints.
      if (recipe.net != Net::kRnn2) append_rows(s.inputs, clip.joints_root, t, kJoints);
      switch (recipe.net) {
        case Net::kRnn2: append_rows(s.labels, clip.joints_root, t, kJoints); break;
        case Net::kRnn3:
          for (int k = 0; k < 3; ++k)
            s.labels.push_back(clip.velocity_root[static_cast<std::size_t>(t) * 3 + k] / recipe.velocity_scale);
          break;
        case Net::kRnn7: append_rows(s.labels, clip.rotations_r6d, t, kClipRotations * 6); break;
        case Net::kRnn8: append_rows(s.labels, clip.contact, t, 2); break;
        default: break;
      }
    }
    samples.push_back(std::move(s));
  }
  for (const auto& s : samples) {
    if (s.inputs.size() != static_cast<std::size_t>(s.frames) * recipe.input_size ||
        s.labels.size() != static_cast<std::size_t>(s.frames) * recipe.output_size)
      throw Error(ErrorKind::kShape, std::string(net_prefix(recipe.net)) + ": sample rows do not match the recipe");
  }
  return samples;
}

}  // namespace robustcap::train
