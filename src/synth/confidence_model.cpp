#include "robustcap/synth/confidence_model.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "random.h"
#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"

namespace robustcap::synth {

using body::kNumLandmarks;

LandmarkGroup landmark_group(int n) noexcept {
  if (n <= 10) return LandmarkGroup::kFace;
  if (n == 11 || n == 12 || n == 23 || n == 24) return LandmarkGroup::kTorso;
  if (n <= 16) return LandmarkGroup::kArm;
  if (n <= 22) return LandmarkGroup::kHand;
  if (n <= 28) return LandmarkGroup::kLeg;
  return LandmarkGroup::kFoot;
}

void ConfidenceModelOptions::validate() const {
  for (int g = 0; g < kNumLandmarkGroups; ++g) {
    const float m = group_median[static_cast<std::size_t>(g)];
    const float sd = group_logit_sd[static_cast<std::size_t>(g)];
    if (!(m > 0.0f && m < 1.0f)) {
      throw Error(ErrorKind::kValue, "ConfidenceModelOptions.group_median[" + std::to_string(g) +
                                         "]: expected a value in (0, 1), got " + std::to_string(m));
    }
    if (!(sd >= 0.0f) || !std::isfinite(sd)) {
      throw Error(ErrorKind::kValue, "ConfidenceModelOptions.group_logit_sd[" + std::to_string(g) +
                                         "]: expected >= 0, got " + std::to_string(sd));
    }
  }
  if (!(shared_logit_sd >= 0.0f) || !std::isfinite(shared_logit_sd)) {
    throw Error(ErrorKind::kValue, "ConfidenceModelOptions.shared_logit_sd: expected >= 0, got " +
                                       std::to_string(shared_logit_sd));
  }
  if (!(correlation_time_s > 0.0f) || !(shared_correlation_time_s > 0.0f)) {
    throw Error(ErrorKind::kValue, "ConfidenceModelOptions: expected correlation times > 0, got " +
                                       std::to_string(correlation_time_s) + " and " +
                                       std::to_string(shared_correlation_time_s));
  }
}

ConfidenceBank ConfidenceBank::from_values(std::vector<float> values, int frames, std::string_view source) {
  if (frames <= 0 || values.size() != static_cast<std::size_t>(frames) * kNumLandmarks) {
    throw Error(ErrorKind::kShape, std::string(source) + ": expected [N,33] confidences with N >= 1, got " +
                                       std::to_string(values.size()) + " values for " + std::to_string(frames) +
                                       " frames");
  }
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (!(values[i] >= 0.0f && values[i] <= 1.0f)) {
      throw Error(ErrorKind::kValue, std::string(source) + ": confidence [" + std::to_string(i / kNumLandmarks) +
                                         "," + std::to_string(i % kNumLandmarks) + "]: expected a value in [0, 1], got " +
                                         std::to_string(values[i]));
    }
  }
  ConfidenceBank bank;
  bank.values_ = std::move(values);
  bank.frames_ = frames;
  return bank;
}

ConfidenceBank ConfidenceBank::load_npy(const std::filesystem::path& path) {
  const io::NpyArray array = io::read_npy(path);
  const auto& shape = array.shape;
  const bool ok = (shape.size() == 2 && shape[1] == kNumLandmarks) ||
                  (shape.size() == 3 && shape[1] == kNumLandmarks && shape[2] == 1);
  if (!ok || shape[0] < 1) {
    throw Error(ErrorKind::kShape,
                path.string() + ": confidence bank is " + array.shape_text() + ", expected [N,33] or [N,33,1] with N >= 1");
  }
  return from_values(array.to_f32(path.string()), static_cast<int>(shape[0]), path.string());
}

void sample_confidences(const ConfidenceModelOptions& model, const ConfidenceBank* bank, int frames, double fps,
                        std::mt19937_64& rng, std::span<float> confidence) {
  if (bank != nullptr) {
    // Spec §6.7 step 6: distinct bank frames, one per output frame (Fisher-Yates on index order).
    std::vector<int> order(static_cast<std::size_t>(bank->frames()));
    int used = static_cast<int>(order.size());
    for (int t = 0; t < frames; ++t) {
      if (used == static_cast<int>(order.size())) {
        std::iota(order.begin(), order.end(), 0);
        for (std::size_t i = order.size() - 1; i > 0; --i) {
          std::swap(order[i], order[detail::uniform_index(rng, i + 1)]);
        }
        used = 0;
      }
      const float* row = bank->frame(order[static_cast<std::size_t>(used++)]);
      std::copy(row, row + kNumLandmarks, confidence.begin() + static_cast<std::ptrdiff_t>(t) * kNumLandmarks);
    }
    return;
  }
  model.validate();
  // Logit-space AR(1) deviations, started from their stationary distribution so there is no
  // warm-up transient: e[t] = phi e[t-1] + sqrt(1 - phi^2) sd N(0, 1), phi = exp(-dt / tau).
  const double dt = 1.0 / fps;
  const float phi = static_cast<float>(std::exp(-dt / model.correlation_time_s));
  const float phi_shared = static_cast<float>(std::exp(-dt / model.shared_correlation_time_s));
  const float innovation = std::sqrt(1.0f - phi * phi);
  const float innovation_shared = std::sqrt(1.0f - phi_shared * phi_shared);
  std::array<float, kNumLandmarks> deviation{};
  std::array<float, kNumLandmarks> sd{}, centre{};
  for (int n = 0; n < kNumLandmarks; ++n) {
    const auto g = static_cast<std::size_t>(landmark_group(n));
    sd[static_cast<std::size_t>(n)] = model.group_logit_sd[g];
    centre[static_cast<std::size_t>(n)] = detail::logit(model.group_median[g]);
  }
  float shared = model.shared_logit_sd * static_cast<float>(detail::normal01(rng));
  for (int n = 0; n < kNumLandmarks; ++n) deviation[static_cast<std::size_t>(n)] = sd[static_cast<std::size_t>(n)] * static_cast<float>(detail::normal01(rng));
  for (int t = 0; t < frames; ++t) {
    if (t > 0) {
      shared = phi_shared * shared + innovation_shared * model.shared_logit_sd * static_cast<float>(detail::normal01(rng));
      for (int n = 0; n < kNumLandmarks; ++n) {
        auto& e = deviation[static_cast<std::size_t>(n)];
        e = phi * e + innovation * sd[static_cast<std::size_t>(n)] * static_cast<float>(detail::normal01(rng));
      }
    }
    for (int n = 0; n < kNumLandmarks; ++n) {
      confidence[static_cast<std::size_t>(t) * kNumLandmarks + n] =
          detail::sigmoid(centre[static_cast<std::size_t>(n)] + deviation[static_cast<std::size_t>(n)] + shared);
    }
  }
}

}  // namespace robustcap::synth
