// 2D keypoints: bbox scale and normalisation (spec §2, §4.3) and supplementary Eq. 2 noise.
#include "robustcap/synth/keypoints.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace robustcap::synth {
namespace {

std::vector<Vec3f> random_frame(std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  std::vector<Vec3f> kp(33);
  for (auto& k : kp) k = Vec3f(u(rng), 1.5f * u(rng), 0.5f + u(rng));
  return kp;
}

TEST(BboxScale, IsTheLargerSideOverAllLandmarks) {
  std::vector<Vec3f> kp(33, Vec3f(0.1f, 0.2f, 0.0f));
  kp[3] = Vec3f(0.5f, 0.25f, 0.0f);   // width 0.4
  kp[30] = Vec3f(0.2f, -0.4f, 1.0f);  // height 0.65
  EXPECT_FLOAT_EQ(bbox_scale(kp), 0.65f);
  EXPECT_FLOAT_EQ(bbox_scale({}), 0.0f);
}

TEST(NormalizeKeypoints, LeftHipKeepsItsScaledPositionOthersAreRelative) {
  std::mt19937_64 rng(1);
  const std::vector<Vec3f> kp = random_frame(rng);
  std::vector<Vec3f> out(33);
  normalize_keypoints(kp, out);
  const float s = bbox_scale(kp);
  EXPECT_FLOAT_EQ(out[23].x(), kp[23].x() / s);
  EXPECT_FLOAT_EQ(out[23].y(), kp[23].y() / s);
  for (int n = 0; n < 33; ++n) {
    EXPECT_FLOAT_EQ(out[n].z(), kp[n].z());
    if (n == 23) continue;
    EXPECT_NEAR(out[n].x(), kp[n].x() / s - kp[23].x() / s, 1e-6f);
    EXPECT_NEAR(out[n].y(), kp[n].y() / s - kp[23].y() / s, 1e-6f);
  }
}

// The relative landmarks do not change when the person moves or changes size in the image.
TEST(NormalizeKeypoints, RelativeLandmarksAreInvariantToScaleAndShift) {
  std::mt19937_64 rng(2);
  const std::vector<Vec3f> kp = random_frame(rng);
  std::vector<Vec3f> moved = kp;
  for (auto& k : moved) k = Vec3f(2.5f * k.x() + 0.3f, 2.5f * k.y() - 0.7f, k.z());
  std::vector<Vec3f> a(33), b(33);
  normalize_keypoints(kp, a);
  normalize_keypoints(moved, b);
  for (int n = 0; n < 33; ++n) {
    if (n == 23) continue;
    EXPECT_NEAR(a[n].x(), b[n].x(), 1e-5f);
    EXPECT_NEAR(a[n].y(), b[n].y(), 1e-5f);
  }
  EXPECT_GT(std::abs(a[23].x() - b[23].x()), 0.01f);  // the hip carries the position cue
}

TEST(NormalizeKeypoints, DegenerateFrameDividesByOneAndMayAlias) {
  std::vector<Vec3f> kp(33, Vec3f(0.2f, -0.1f, 0.5f));
  normalize_keypoints(kp, kp);
  EXPECT_FLOAT_EQ(kp[23].x(), 0.2f);
  EXPECT_FLOAT_EQ(kp[0].x(), 0.0f);
  EXPECT_FLOAT_EQ(kp[0].z(), 0.5f);
}

TEST(ProjectKeypoints, DividesByDepth) {
  const std::vector<Vec3f> p = {Vec3f(1.0f, -2.0f, 4.0f), Vec3f(0.0f, 0.0f, -1.0f)};
  const std::vector<float> c = {0.9f, 0.1f};
  std::vector<Vec3f> kp(2);
  project_keypoints(p, c, kp);
  EXPECT_TRUE(kp[0].isApprox(Vec3f(0.25f, -0.5f, 0.9f)));
  EXPECT_TRUE(kp[1].isApprox(Vec3f(0.0f, 0.0f, 0.1f)));
}

// Supplementary Eq. 2: sd = 0.003 (1 - c), unbiased, confidence untouched.
TEST(KeypointNoise, HasTheConfidenceDependentStandardDeviation) {
  for (float c : {0.0f, 0.4f, 0.9f, 1.0f}) {
    const int n = 40000;
    std::vector<Vec3f> kp(n, Vec3f(0.1f, -0.2f, c));
    std::mt19937_64 rng(11);
    add_keypoint_noise(0.003f, rng, kp);
    double sx = 0, sxx = 0, sy = 0, syy = 0;
    for (const auto& k : kp) {
      sx += k.x() - 0.1;
      sxx += (k.x() - 0.1) * (k.x() - 0.1);
      sy += k.y() + 0.2;
      syy += (k.y() + 0.2) * (k.y() + 0.2);
      ASSERT_EQ(k.z(), c);
    }
    const double expected = 0.003 * (1.0 - c);
    EXPECT_NEAR(std::sqrt(sxx / n), expected, 0.03 * expected + 1e-8) << c;
    EXPECT_NEAR(std::sqrt(syy / n), expected, 0.03 * expected + 1e-8) << c;
    EXPECT_NEAR(sx / n, 0.0, 4.0 * expected / std::sqrt(n) + 1e-8) << c;
  }
}

}  // namespace
}  // namespace robustcap::synth
