// Virtual IMU synthesis (spec §6.1, §6.2) against analytic trajectories and forward kinematics.
#include "robustcap/synth/imu_synthesis.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/synth/procedural_motion.h"

namespace robustcap::synth {
namespace {

// Uniform circular motion: |a| = omega^2 r towards the centre. The smoothed second difference
// underestimates it by about (n omega / fps)^2 / 12, so wider smoothing is checked on slower turns.
TEST(SynthesizeAcceleration, CircularMotionMatchesCentripetalWithinOnePercent) {
  const double fps = 60.0;
  const float r = 0.7f;
  const Vec3f centre(0.3f, 1.1f, -2.0f);
  const int T = 240;
  for (const auto [n, turns_per_s] : {std::pair{1, 1.2}, std::pair{2, 1.2}, std::pair{4, 0.6}}) {
    const double omega = 2.0 * std::numbers::pi * turns_per_s;
    std::vector<Vec3f> p(T), acc(T);
    for (int t = 0; t < T; ++t) {
      const double a = omega * t / fps;
      p[t] = centre + Vec3f(r * std::cos(a), 0.0f, r * std::sin(a));
    }
    synthesize_acceleration(p, 1, fps, n, acc);
    const float expected = static_cast<float>(omega * omega * r);
    for (int t = 1; t < T - 1; ++t) {
      const Vec3f inward = (centre - p[t]).normalized();
      EXPECT_NEAR(acc[t].norm(), expected, 0.01f * expected) << "n=" << n << " t=" << t;
      EXPECT_GT(acc[t].normalized().dot(inward), 0.9999f) << "n=" << n << " t=" << t;
    }
    EXPECT_EQ(acc[0], Vec3f::Zero());
    EXPECT_EQ(acc[T - 1], Vec3f::Zero());
  }
}

// Constant acceleration: every second difference is exact, at any frame rate (fps^2, not 3600).
TEST(SynthesizeAcceleration, ConstantAccelerationIsExactAtAnyFrameRate) {
  const Vec3f a(0.5f, -3.0f, 2.0f), v0(1.0f, 0.2f, -0.4f), p0(0.1f, 0.9f, 0.3f);
  for (double fps : {30.0, 60.0, 120.0}) {
    for (int n : {1, 2, 3}) {
      const int T = 50;
      std::vector<Vec3f> p(T), acc(T);
      for (int t = 0; t < T; ++t) {
        const float s = static_cast<float>(t / fps);
        p[t] = p0 + v0 * s + 0.5f * a * s * s;
      }
      synthesize_acceleration(p, 1, fps, n, acc);
      for (int t = 1; t < T - 1; ++t) {
        EXPECT_LT((acc[t] - a).norm(), 0.01f * a.norm()) << "fps=" << fps << " n=" << n << " t=" << t;
      }
    }
  }
}

// Spec §6.1 edges: which formula each frame uses. A trajectory whose second difference depends on
// the step tells them apart: p[t] = t^4 (1-D).
TEST(SynthesizeAcceleration, EdgeFramesUseTheUnsmoothedFormula) {
  const int T = 9, n = 3;
  const double fps = 10.0;
  std::vector<Vec3f> p(T), acc(T);
  for (int t = 0; t < T; ++t) p[t] = Vec3f(static_cast<float>(std::pow(t, 4) * 1e-3), 0.0f, 0.0f);
  synthesize_acceleration(p, 1, fps, n, acc);
  const auto x = [&](int t) { return p[t].x(); };
  for (int t = 0; t < T; ++t) {
    float expected = 0.0f;
    if (t >= n && t <= T - 1 - n) {
      expected = (x(t - n) + x(t + n) - 2 * x(t)) * 100.0f / (n * n);
    } else if (t > 0 && t < T - 1) {
      expected = (x(t - 1) + x(t + 1) - 2 * x(t)) * 100.0f;
    }
    EXPECT_NEAR(acc[t].x(), expected, 1e-5f * std::abs(expected) + 1e-6f) << "t=" << t;
  }
}

TEST(SynthesizeAcceleration, SitesAreIndependentAndShortClipsAreZero) {
  std::vector<Vec3f> p = {Vec3f(0, 0, 0), Vec3f(5, 5, 5), Vec3f(1, 0, 0), Vec3f(5, 5, 5)};
  std::vector<Vec3f> acc(4, Vec3f::Constant(9.0f));
  synthesize_acceleration(p, 2, 60.0, 2, acc);  // two frames of two sites
  for (const Vec3f& a : acc) EXPECT_EQ(a, Vec3f::Zero());
  // Three frames, n = 2: the middle frame falls back to n = 1; site 1 is static.
  p = {Vec3f(0, 0, 0), Vec3f(1, 1, 1), Vec3f(1, 0, 0), Vec3f(1, 1, 1), Vec3f(4, 0, 0), Vec3f(1, 1, 1)};
  acc.assign(6, Vec3f::Zero());
  synthesize_acceleration(p, 2, 60.0, 2, acc);
  EXPECT_FLOAT_EQ(acc[2].x(), (0.0f + 4.0f - 2.0f) * 3600.0f);
  EXPECT_EQ(acc[3], Vec3f::Zero());
}

TEST(AccelerationOptions, RejectsSmoothingBelowOne) {
  AccelerationOptions options;
  options.smoothing = 0;
  EXPECT_THROW(options.validate(), Error);
  try {
    options.validate();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kValue);
    EXPECT_NE(std::string(e.what()).find("got 0"), std::string::npos);
  }
}

// Spec §6.2: IMU orientations are the global rotations of kImuJoint from forward kinematics, and
// accelerations are spec §6.1 of the IMU sites.
TEST(SynthesizeImus, OrientationsEqualForwardKinematicsAndAccelerationsTheSites) {
  const body::BodyModel model = body::BodyModel::default_body();
  WalkOptions walk;
  walk.frames = 90;
  const motion::Motion motion = make_walking_motion(walk);
  PosedSequence posed;
  pose_sequence(model, motion, posed);
  VirtualImus imus;
  synthesize_imus(posed, AccelerationOptions{}, imus);
  ASSERT_EQ(imus.orientations.size(), 90u * 6);
  std::vector<Mat3f> global(24);
  std::vector<Vec3f> joints(24), sites(6);
  std::vector<Vec3f> site_track(90 * 6);
  for (int t = 0; t < 90; ++t) {
    body::forward_kinematics(model, std::span<const Mat3f>(motion.frame_rotations(t), 24), motion.root_positions[t],
                             global, joints);
    body::imu_positions(model, global, joints, sites);
    for (int i = 0; i < 6; ++i) {
      EXPECT_TRUE(imus.orientations[t * 6 + i].isApprox(global[body::kImuJoint[i]], 1e-6f)) << t << " " << i;
      site_track[t * 6 + i] = sites[i];
    }
  }
  std::vector<Vec3f> acc(site_track.size());
  synthesize_acceleration(site_track, 6, 60.0, 2, acc);
  for (std::size_t k = 0; k < acc.size(); ++k) EXPECT_LT((acc[k] - imus.accelerations[k]).norm(), 1e-3f) << k;
  // The pelvis IMU carries the root orientation.
  EXPECT_TRUE(imus.orientations[5].isApprox(posed.global_rotations[0]));
}

TEST(PoseSequence, RejectsMismatchedMotionArrays) {
  motion::Motion motion;
  motion.resize(3);
  motion.local_rotations.pop_back();
  motion.source = "broken.bvh";
  PosedSequence posed;
  try {
    pose_sequence(body::BodyModel::default_body(), motion, posed);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(std::string(e.what()).find("broken.bvh"), std::string::npos);
  }
}

// The procedural walk moves as specified: the root's mean speed along the path equals speed_mps.
TEST(ProceduralWalk, RootMovesAtTheRequestedSpeed) {
  WalkOptions walk;
  walk.frames = 601;
  walk.turn_deg_per_s = 0.0f;
  const motion::Motion m = make_walking_motion(walk);
  const Vec3f d = m.root_positions.back() - m.root_positions.front();
  EXPECT_NEAR(Eigen::Vector2f(d.x(), d.z()).norm() / 10.0f, walk.speed_mps, 1e-3f);
  walk.fps = 0.0;
  EXPECT_THROW(make_walking_motion(walk), Error);
}

}  // namespace
}  // namespace robustcap::synth
