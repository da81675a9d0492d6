// The live packet and pose structs start from defined values (identity rotations, zero vectors),
// not from whatever was in memory: `std::array<Eigen type, N>{}` would leave them unset.
#include <gtest/gtest.h>

#include "robustcap/live/engine.h"
#include "robustcap/live/packets.h"
#include "support/over_garbage.h"

namespace robustcap {
namespace {

using test::expect_all_identity;
using test::expect_all_zero;
using test::OverGarbage;

TEST(LiveDefaultValues, ImuPacketStartsAtRestWithZeroAcceleration) {
  OverGarbage<live::ImuPacket> packet;
  expect_all_identity(packet->camera_R_bone, "camera_R_bone");
  expect_all_zero(packet->acc_camera, "acc_camera");
}

TEST(LiveDefaultValues, PoseFrameStartsAtRest) {
  OverGarbage<live::PoseFrame> pose;
  expect_all_identity(pose->local_rotations, "local_rotations");
  EXPECT_TRUE(pose->p_camera_root.isZero(0.0f));
}

}  // namespace
}  // namespace robustcap
