#pragma once
// 2D keypoints on the z = 1 plane: projection, detector noise (supplementary Eq. 2) and rnn4's
// normalisation (spec §4.3 step 3).
// The normalisation itself lives in body/keypoint_normalization.h, shared with the estimator.
#include <random>
#include <span>

#include "robustcap/math/rotation.h"

namespace robustcap::synth {

using math::Vec3f;

// Spec §2 get_bbox_scale: max(max x - min x, max y - min y) over all points (channels 0 and 1,
// confidence ignored). Zero for an empty span.
float bbox_scale(std::span<const Vec3f> kp2d);

// Spec §4.3 step 3 for one frame of 33 landmarks (x, y, conf): x, y divided by the bbox scale s;
// every landmark except 23 (left hip) made relative to landmark 23; landmark 23 keeps its own
// scaled absolute value; confidence untouched. A degenerate frame (s = 0) divides by 1 instead.
// `in` and `out` have 33 elements and may alias.
void normalize_keypoints(std::span<const Vec3f> in, std::span<Vec3f> out);

// Projects camera-frame points to the z = 1 plane: kp2d = (X/Z, Y/Z, confidence). Points at depth
// <= 1e-6 m project to (0, 0) (callers treat them as out of view). `confidence` has one value per point.
void project_keypoints(std::span<const Vec3f> p_camera, std::span<const float> confidence, std::span<Vec3f> kp2d);

// Supplementary Eq. 2 detector noise on projected keypoints: x ~ N(x, (noise_scale (1 - c))^2),
// likewise y, using each point's own confidence c (third channel). Two normal draws per point.
void add_keypoint_noise(float noise_scale, std::mt19937_64& rng, std::span<Vec3f> kp2d);

}  // namespace robustcap::synth
