#include "robustcap/synth/keypoints.h"

#include <algorithm>
#include <cassert>
#include <limits>

#include "random.h"
#include "robustcap/body/skeleton.h"

namespace robustcap::synth {
namespace {
constexpr int kLeftHipLandmark = 23;  // carries the global position cue (spec §4.3)
}

float bbox_scale(std::span<const Vec3f> kp2d) {
  if (kp2d.empty()) return 0.0f;
  float x_lo = std::numeric_limits<float>::infinity(), y_lo = x_lo;
  float x_hi = -x_lo, y_hi = -x_lo;
  for (const Vec3f& p : kp2d) {
    x_lo = std::min(x_lo, p.x());
    x_hi = std::max(x_hi, p.x());
    y_lo = std::min(y_lo, p.y());
    y_hi = std::max(y_hi, p.y());
  }
  return std::max(x_hi - x_lo, y_hi - y_lo);
}

void normalize_keypoints(std::span<const Vec3f> in, std::span<Vec3f> out) {
  assert(in.size() == body::kNumLandmarks && out.size() == body::kNumLandmarks);
  float s = bbox_scale(in);
  if (!(s > 0.0f)) s = 1.0f;
  const float hip_x = in[kLeftHipLandmark].x() / s;
  const float hip_y = in[kLeftHipLandmark].y() / s;
  for (std::size_t n = 0; n < in.size(); ++n) {
    const float conf = in[n].z();
    if (static_cast<int>(n) == kLeftHipLandmark) {
      out[n] = Vec3f(hip_x, hip_y, conf);
    } else {
      out[n] = Vec3f(in[n].x() / s - hip_x, in[n].y() / s - hip_y, conf);
    }
  }
}

void project_keypoints(std::span<const Vec3f> p_camera, std::span<const float> confidence, std::span<Vec3f> kp2d) {
  assert(p_camera.size() == confidence.size() && p_camera.size() == kp2d.size());
  for (std::size_t i = 0; i < p_camera.size(); ++i) {
    const Vec3f& p = p_camera[i];
    if (p.z() > 1e-6f) {
      kp2d[i] = Vec3f(p.x() / p.z(), p.y() / p.z(), confidence[i]);
    } else {
      kp2d[i] = Vec3f(0.0f, 0.0f, confidence[i]);
    }
  }
}

void add_keypoint_noise(float noise_scale, std::mt19937_64& rng, std::span<Vec3f> kp2d) {
  for (Vec3f& k : kp2d) {
    const float sd = noise_scale * (1.0f - k.z());
    const float nx = static_cast<float>(detail::normal01(rng));
    const float ny = static_cast<float>(detail::normal01(rng));
    k.x() += sd * nx;
    k.y() += sd * ny;
  }
}

}  // namespace robustcap::synth
