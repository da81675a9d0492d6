// Metric primitives against hand-computed cases.
#include "robustcap/eval/metrics.h"

#include <gtest/gtest.h>

#include "robustcap/base/error.h"

#include <cmath>
#include <random>
#include <vector>

namespace robustcap::eval {
namespace {

constexpr double kPi = 3.14159265358979323846;

Mat3f rotation_about(const Vec3f& axis, float angle_rad) {
  return Eigen::AngleAxisf(angle_rad, axis.normalized()).toRotationMatrix();
}

std::vector<Vec3f> random_points(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Vec3f> points(static_cast<std::size_t>(n));
  for (auto& p : points) p = Vec3f(u(rng), u(rng), u(rng));
  return points;
}

TEST(AngleBetween, KnownRotationGivesItsAngle) {
  const Vec3f axis(0.3f, -0.5f, 0.8f);
  const Mat3f a = rotation_about(Vec3f(1, 2, 3), 0.7f);
  for (double angle : {0.0, 1e-4, 0.25, 1.0, 2.0, 3.0, kPi - 1e-3}) {
    const Mat3f b = a * rotation_about(axis, static_cast<float>(angle));
    EXPECT_NEAR(angle_between_rad(a, b), angle, 2e-6) << angle;
    EXPECT_NEAR(angle_between_rad(b, a), angle, 2e-6) << angle;
  }
}

TEST(AngleBetween, HalfTurnIsPi) {
  Mat3f half_turn = Mat3f::Identity();
  half_turn(0, 0) = -1;
  half_turn(1, 1) = -1;
  EXPECT_NEAR(angle_between_rad(Mat3f::Identity(), half_turn), kPi, 1e-6);
}

TEST(MeanDistance, KnownOffsetGivesItsLength) {
  const auto points = random_points(14, 1);
  std::vector<Vec3f> shifted = points;
  const Vec3f offset(0.03f, -0.04f, 0.0f);  // 5 cm
  for (auto& p : shifted) p += offset;
  EXPECT_NEAR(mean_distance_m(points, shifted), 0.05, 1e-6);
  // A pure offset is removed by Procrustes.
  EXPECT_NEAR(procrustes_mean_distance_m(shifted, points), 0.0, 1e-6);
}

TEST(Procrustes, ScaledRotatedTranslatedCopyAlignsExactly) {
  const auto truth = random_points(14, 2);
  const Mat3f R = rotation_about(Vec3f(-1, 0.2f, 0.4f), 2.1f);
  const float scale = 1.7f;
  const Vec3f t(0.5f, -2.0f, 3.0f);
  // predicted = (R^T (y - t)) / scale, so the transform mapping predicted onto truth is (scale, R, t).
  std::vector<Vec3f> predicted;
  for (const auto& y : truth) predicted.push_back(R.transpose() * (y - t) / scale);
  const Similarity s = procrustes(predicted, truth);
  EXPECT_NEAR(s.scale, scale, 1e-5);
  EXPECT_LT((s.rotation - R.cast<double>()).norm(), 1e-5);
  EXPECT_LT((s.translation - t.cast<double>()).norm(), 1e-5);
  EXPECT_NEAR(procrustes_mean_distance_m(predicted, truth), 0.0, 1e-5);
  EXPECT_GT(mean_distance_m(predicted, truth), 0.5);
}

TEST(Procrustes, NeverReflects) {
  // A mirrored copy cannot be aligned by a rotation: the residual stays and R is proper.
  const auto truth = random_points(14, 3);
  std::vector<Vec3f> mirrored = truth;
  for (auto& p : mirrored) p.x() = -p.x();
  const Similarity s = procrustes(mirrored, truth);
  EXPECT_NEAR(s.rotation.determinant(), 1.0, 1e-9);
  EXPECT_GT(procrustes_mean_distance_m(mirrored, truth), 0.05);
}

TEST(Procrustes, ReducesErrorOfNoisyCopy) {
  const auto truth = random_points(14, 4);
  const Mat3f R = rotation_about(Vec3f(0, 1, 0), 0.6f);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  std::vector<Vec3f> predicted;
  for (const auto& y : truth) predicted.push_back(R * y * 0.8f + Vec3f(noise(rng), noise(rng), noise(rng)));
  const double pa = procrustes_mean_distance_m(predicted, truth);
  EXPECT_LT(pa, mean_distance_m(predicted, truth));
  EXPECT_LT(pa, 0.03);  // about the noise level, far below the unaligned error
}

TEST(Procrustes, CoincidentPredictionMapsToCentroid) {
  const auto truth = random_points(5, 6);
  std::vector<Vec3f> predicted(truth.size(), Vec3f(1, 1, 1));
  const Similarity s = procrustes(predicted, truth);
  EXPECT_EQ(s.scale, 0.0);
  Vec3d centroid = Vec3d::Zero();
  for (const auto& y : truth) centroid += y.cast<double>() / 5.0;
  EXPECT_LT((s.apply(Vec3d(1, 1, 1)) - centroid).norm(), 1e-6);
}

TEST(Jitter, ConstantAccelerationHasNone) {
  // p(t) = p0 + v t + a t^2 / 2 has zero third derivative.
  const double fps = 60;
  const int frames = 30, points = 3;
  std::vector<Vec3f> positions;
  for (int f = 0; f < frames; ++f) {
    const float t = static_cast<float>(f / fps);
    for (int j = 0; j < points; ++j) {
      positions.push_back(Vec3f(0.1f * j, 1, 0) + Vec3f(1, 2, -1) * t + 0.5f * Vec3f(0, -9.81f, 3.0f) * t * t);
    }
  }
  const auto jitter = jitter_per_frame_m_s3(positions, points, fps);
  ASSERT_EQ(jitter.size(), static_cast<std::size_t>(frames - 3));
  // Float positions: the residual is rounding amplified by fps^3, far below a real jerk.
  for (double j : jitter) EXPECT_LT(j, 50.0);
}

TEST(Jitter, CubicTrajectoryGivesItsJerk) {
  // p(t) = c t^3 along x: third derivative 6c exactly (finite differences are exact for cubics).
  const double fps = 60, c = 2.0;
  std::vector<Vec3f> positions;
  for (int f = 0; f < 12; ++f) {
    const double t = f / fps;
    positions.push_back(Vec3f(static_cast<float>(c * t * t * t), 0, 0));
  }
  const auto jitter = jitter_per_frame_m_s3(positions, 1, fps);
  ASSERT_EQ(jitter.size(), 9u);
  for (double j : jitter) EXPECT_NEAR(j, 6.0 * c, 0.05);
  EXPECT_TRUE(jitter_per_frame_m_s3(std::span<const Vec3f>(positions).first(3), 1, fps).empty());
}

TEST(TranslationError, AlignmentsShiftByTheChosenFrame) {
  const std::vector<Vec3f> truth = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  // Constant offset (0, 1, 0) plus a drift of 0.5 m in z on the last frame.
  const std::vector<Vec3f> predicted = {{0, 1, 0}, {1, 1, 0}, {2, 1, 0.5f}};
  const auto none = translation_errors_m(predicted, truth, TranslationAlignment::kNone);
  EXPECT_NEAR(none[0], 1.0, 1e-6);
  EXPECT_NEAR(none[2], std::sqrt(1.25), 1e-6);
  const auto first = translation_errors_m(predicted, truth, TranslationAlignment::kFirstFrame);
  EXPECT_NEAR(first[0], 0.0, 1e-7);
  EXPECT_NEAR(first[1], 0.0, 1e-7);
  EXPECT_NEAR(first[2], 0.5, 1e-6);
  const auto last = translation_errors_m(predicted, truth, TranslationAlignment::kLastFrame);
  EXPECT_NEAR(last[0], 0.5, 1e-6);
  EXPECT_NEAR(last[2], 0.0, 1e-7);
}

TEST(MetricsOptions, RejectsBadFps) {
  MetricsOptions options;
  EXPECT_NO_THROW(options.validate());
  options.fps = 0;
  EXPECT_THROW(options.validate(), Error);
  options.fps = std::nan("");
  EXPECT_THROW(options.validate(), Error);
}

}  // namespace
}  // namespace robustcap::eval
