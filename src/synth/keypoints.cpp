#include "robustcap/synth/keypoints.h"

#include "robustcap/body/keypoint_normalization.h"

#include <algorithm>
#include <cassert>
#include <limits>

#include "random.h"
#include "robustcap/body/skeleton.h"

namespace robustcap::synth {
namespace {
static_assert(sizeof(Vec3f) == 3 * sizeof(float), "Vec3f spans are packed (x, y, confidence) floats");
std::span<const float> flat(std::span<const Vec3f> points) {
  return {points.empty() ? nullptr : points.front().data(), 3 * points.size()};
}
}  // namespace

float bbox_scale(std::span<const Vec3f> kp2d) { return body::keypoint_bbox_scale(flat(kp2d)); }

void normalize_keypoints(std::span<const Vec3f> in, std::span<Vec3f> out) {
  assert(in.size() == body::kNumLandmarks && out.size() == body::kNumLandmarks);
  body::normalize_keypoints(flat(in), {out.front().data(), 3 * out.size()});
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
