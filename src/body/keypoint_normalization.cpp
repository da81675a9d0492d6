#include "robustcap/body/keypoint_normalization.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstddef>

#include "robustcap/body/skeleton.h"

namespace robustcap::body {
namespace {
constexpr std::size_t kLeftHipLandmark = 23;  // keeps its absolute position in rnn4's input
}

float keypoint_bbox_scale(std::span<const float> xyc) noexcept {
  if (xyc.size() < 3) return 0.0f;
  float min_x = xyc[0], max_x = xyc[0], min_y = xyc[1], max_y = xyc[1];
  for (std::size_t i = 0; i + 2 < xyc.size(); i += 3) {
    min_x = std::min(min_x, xyc[i]);
    max_x = std::max(max_x, xyc[i]);
    min_y = std::min(min_y, xyc[i + 1]);
    max_y = std::max(max_y, xyc[i + 1]);
  }
  return std::max(max_x - min_x, max_y - min_y);
}

bool normalize_keypoints(std::span<const float> xyc, std::span<float> out) noexcept {
  assert(xyc.size() == 3 * static_cast<std::size_t>(kNumLandmarks) && out.size() == xyc.size());
  float scale = keypoint_bbox_scale(xyc);
  const bool valid = scale > 0.0f && std::isfinite(scale);
  if (!valid) scale = 1.0f;
  // Read the reference before writing: out may alias the input.
  const float ref_x = xyc[3 * kLeftHipLandmark] / scale;
  const float ref_y = xyc[3 * kLeftHipLandmark + 1] / scale;
  for (std::size_t n = 0; n < static_cast<std::size_t>(kNumLandmarks); ++n) {
    float x = xyc[3 * n] / scale, y = xyc[3 * n + 1] / scale;
    const float confidence = xyc[3 * n + 2];
    if (n != kLeftHipLandmark) {
      x -= ref_x;
      y -= ref_y;
    }
    out[3 * n] = x;
    out[3 * n + 1] = y;
    out[3 * n + 2] = confidence;
  }
  return valid;
}

}  // namespace robustcap::body
