// The frame and output structs start from defined values (identity rotations, zero vectors), not
// from whatever was in memory: `std::array<Eigen type, N>{}` would leave them unset.
#include <gtest/gtest.h>

#include "robustcap/fusion/estimator.h"
#include "support/over_garbage.h"

namespace robustcap {
namespace {

using test::expect_all_identity;
using test::expect_all_zero;
using test::OverGarbage;

TEST(DefaultValues, SensorFrameStartsAtRestWithZeroAcceleration) {
  OverGarbage<fusion::SensorFrame> f;
  expect_all_identity(f->camera_R_bone, "camera_R_bone");
  expect_all_zero(f->acc_camera, "acc_camera");
  for (const auto& kp : f->kp2d) EXPECT_TRUE(kp[0] == 0.0f && kp[1] == 0.0f && kp[2] == 0.0f);
}

TEST(DefaultValues, EstimateStartsAtIdentityAndZero) {
  OverGarbage<fusion::Estimate> e;
  expect_all_identity(e->local_rotations, "local_rotations");
  expect_all_zero(e->inertial_joints_root, "inertial_joints_root");
  expect_all_zero(e->visual_joints_camera, "visual_joints_camera");
  expect_all_zero(e->fused_joints_root, "fused_joints_root");
  expect_all_zero(e->foot_offsets_camera, "foot_offsets_camera");
  expect_all_zero(e->synthetic_landmarks_camera, "synthetic_landmarks_camera");
  expect_all_zero(e->synthetic_joints_camera, "synthetic_joints_camera");
  expect_all_zero(e->updater_visual_joints_camera, "updater_visual_joints_camera");
  EXPECT_TRUE(e->p_camera_root.isZero(0.0f));
}

}  // namespace
}  // namespace robustcap
