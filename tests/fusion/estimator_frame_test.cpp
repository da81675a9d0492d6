// Bad frames are rejected with a Status naming the array, and leave the stream untouched.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "fusion/reference_support.h"
#include "robustcap/fusion/estimator.h"

namespace robustcap::fusion {
namespace {

using testing::ReferenceSequence;

struct Fixture {
  MethodWeights weights = MethodWeights::load(testing::reference_dir() / "weights.pt");
  body::BodyModel body = body::BodyModel::load_smpl_npz(testing::reference_body_path());
  ReferenceSequence seq{"seq_a_first_frame"};
};
Fixture& fixture() {
  static Fixture f;
  return f;
}

void expect_same(const Estimate& a, const Estimate& b, int t) {
  ASSERT_EQ(a.p_camera_root, b.p_camera_root) << "frame " << t;
  for (int j = 0; j < 24; ++j) ASSERT_EQ(a.local_rotations[j], b.local_rotations[j]) << "frame " << t;
  ASSERT_EQ(a.contact, b.contact);
  ASSERT_EQ(a.floor_samples, b.floor_samples);
}

// Runs the sequence twice: once clean, once with `corrupt` applied to a copy of frame `bad_at`
// injected before it (rejected); every later output must be identical.
void check_rejected(const std::function<void(SensorFrame&, FrameOptions&)>& corrupt, const std::string& expect_in_msg,
                    int bad_at) {
  auto& fx = fixture();
  Estimator clean(fx.weights, fx.body), dirty(fx.weights, fx.body);
  clean.set_gravity(fx.seq.gravity);
  dirty.set_gravity(fx.seq.gravity);
  SensorFrame f;
  FrameOptions fo;
  Estimate ea, eb;
  for (int t = 0; t < bad_at + 40; ++t) {
    fx.seq.frame(t, f, fo);
    if (t == bad_at) {
      SensorFrame bad = f;
      FrameOptions bad_fo = fo;
      corrupt(bad, bad_fo);
      Estimate untouched;
      untouched.confidence = -123;
      const Status st = dirty.step(bad, bad_fo, untouched);
      ASSERT_FALSE(st.ok()) << "accepted: " << expect_in_msg;
      EXPECT_EQ(st.kind(), ErrorKind::kValue);
      EXPECT_NE(std::string(st.message()).find(expect_in_msg), std::string::npos) << st.message();
      EXPECT_EQ(untouched.confidence, -123) << "output written on a rejected frame";
    }
    ASSERT_TRUE(clean.step(f, fo, ea).ok());
    ASSERT_TRUE(dirty.step(f, fo, eb).ok());
    expect_same(ea, eb, t);
  }
}

TEST(EstimatorFrame, NaNKeypointRejected) {
  check_rejected([](SensorFrame& f, FrameOptions&) { f.kp2d[5][0] = std::nanf(""); }, "kp2d landmark 5: expected finite values, got (nan", 0);
}
TEST(EstimatorFrame, InfiniteAccelerationRejected) {
  check_rejected([](SensorFrame& f, FrameOptions&) { f.acc_camera[3][1] = INFINITY; }, "imu_acc imu 3: expected finite values", 20);
}
TEST(EstimatorFrame, NaNOrientationRejected) {
  check_rejected([](SensorFrame& f, FrameOptions&) { f.camera_R_bone[5](1, 1) = std::nanf(""); },
                 "imu_ori imu 5: expected finite values", 30);
}
TEST(EstimatorFrame, NonRotationRejected) {
  check_rejected([](SensorFrame& f, FrameOptions&) { f.camera_R_bone[2] *= 1.01f; }, "imu_ori imu 2: expected a rotation matrix", 45);
  check_rejected([](SensorFrame& f, FrameOptions&) { f.camera_R_bone[0].row(0) *= -1.0f; }, "det", 45);
}
TEST(EstimatorFrame, ConfidenceOutOfRangeRejected) {
  check_rejected([](SensorFrame& f, FrameOptions&) { f.kp2d[32][2] = 1.5f; }, "kp2d landmark 32: expected a confidence in [0,1], got 1.5", 10);
  check_rejected([](SensorFrame& f, FrameOptions&) { f.kp2d[0][2] = -0.01f; }, "confidence in [0,1]", 10);
}
TEST(EstimatorFrame, NaNFirstTranRejected) {
  check_rejected([](SensorFrame&, FrameOptions& fo) { fo.first_tran = math::Vec3f(0, std::nanf(""), 1); },
                 "first_tran", 0);
}
TEST(EstimatorFrame, DegenerateBoxRejectedOnlyWhenVisionRuns) {
  // All landmarks at one point with high confidence: rnn4's normalisation would divide by 0.
  check_rejected(
      [](SensorFrame& f, FrameOptions&) {
        for (auto& p : f.kp2d) p = {0.1f, 0.2f, 0.9f};
      },
      "bbox scale of 0", 12);
  // The same keypoints with confidence 0 (no detection, not a first frame) are fine: vision is off.
  auto& fx = fixture();
  Estimator est(fx.weights, fx.body);
  SensorFrame f;
  FrameOptions fo;
  Estimate e;
  fx.seq.frame(1, f, fo);
  for (auto& p : f.kp2d) p = {0.0f, 0.0f, 0.0f};
  EXPECT_TRUE(est.step(f, fo, e).ok());
  EXPECT_TRUE(e.branches.low);
  EXPECT_TRUE(e.p_camera_root.allFinite());
}

}  // namespace
}  // namespace robustcap::fusion
