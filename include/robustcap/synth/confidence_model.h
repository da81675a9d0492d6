#pragma once
// Per-landmark detector confidences for synthetic 2D keypoints (docs/confidence-model.md).
//
// Two sources: a parametric model that behaves like MediaPipe Pose's visibility (high and steady on
// the torso and limbs, lower on face and hands, correlated over time), or a bank of recorded
// confidences ([N,33] .npy) sampled as spec §6.7 step 6.
#include <array>
#include <cstdint>
#include <filesystem>
#include <random>
#include <span>
#include <vector>

#include "robustcap/body/skeleton.h"

namespace robustcap::synth {

// Landmark groups of the 33 MediaPipe landmarks; each has its own confidence level.
enum class LandmarkGroup : std::uint8_t { kFace, kTorso, kArm, kHand, kLeg, kFoot };
inline constexpr int kNumLandmarkGroups = 6;
// face 0-10, torso 11 12 23 24, arm 13-16, hand 17-22, leg 25-28, foot 29-32.
LandmarkGroup landmark_group(int landmark) noexcept;

struct ConfidenceModelOptions {
  // Median confidence of each group (LandmarkGroup order) on a clean, fully visible frame. The
  // model works in logit space, so the median maps to logit(median) and values stay in (0, 1).
  std::array<float, kNumLandmarkGroups> group_median = {0.90f, 0.985f, 0.96f, 0.82f, 0.96f, 0.92f};
  // Stationary standard deviation (logit units) of each landmark's own AR(1) deviation.
  std::array<float, kNumLandmarkGroups> group_logit_sd = {0.45f, 0.35f, 0.45f, 0.6f, 0.45f, 0.5f};
  float correlation_time_s = 0.4f;        // time constant of each landmark's AR(1) deviation
  float shared_logit_sd = 0.25f;          // sd of a deviation shared by all landmarks (detector mood)
  float shared_correlation_time_s = 2.0f; // its time constant
  // Throws robustcap::Error(kValue) naming the field (medians in (0,1), sds >= 0, times > 0).
  void validate() const;
};

// A bank of recorded confidences, N frames x 33 landmarks, values in [0, 1].
class ConfidenceBank {
 public:
  // Reads an .npy of shape [N,33] or [N,33,1] (any numeric dtype). Throws robustcap::Error naming
  // the file: kShape for other shapes or N = 0, kValue for values outside [0, 1] or not finite.
  static ConfidenceBank load_npy(const std::filesystem::path& path);
  static ConfidenceBank from_values(std::vector<float> values, int frames, std::string_view source);
  int frames() const noexcept { return frames_; }
  const float* frame(int i) const noexcept { return values_.data() + static_cast<std::size_t>(i) * body::kNumLandmarks; }

 private:
  std::vector<float> values_;
  int frames_ = 0;
};

// Fills confidence[t * 33 + n] for `frames` frames at `fps`.
// With a bank: spec §6.7 step 6, T distinct bank frames drawn without replacement, one per output
// frame (when T > N, successive independent permutations of the bank are concatenated).
// Without: the parametric model, a fresh stationary start per call.
void sample_confidences(const ConfidenceModelOptions& model, const ConfidenceBank* bank, int frames, double fps,
                        std::mt19937_64& rng, std::span<float> confidence);

}  // namespace robustcap::synth
