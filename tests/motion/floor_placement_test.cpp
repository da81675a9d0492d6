// motion::lowest_sole_height and place_on_floor_at_origin on a CMU walk: the placed take's lowest
// sole is at y = 0 and its first root at the horizontal origin, the body moves rigidly (one
// translation for every frame, rotations untouched), a body lifted by h reports a floor h higher,
// and the sole sites, not the foot joints, set the floor.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <limits>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/motion/floor_placement.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::motion {
namespace {

const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";

// Lowest foot joint (ankles, feet) over the take, Y.
float lowest_foot_joint(const Motion& m, const body::BodyModel& body) {
  std::array<Mat3f, body::kNumJoints> global;
  std::array<Vec3f, body::kNumJoints> joints;
  float lowest = std::numeric_limits<float>::infinity();
  for (int t = 0; t < m.frames(); ++t) {
    body::forward_kinematics(body, std::span<const Mat3f>(m.frame_rotations(t), body::kNumJoints), m.root_positions[t],
                             global, joints);
    for (body::Joint j : {body::Joint::kLeftAnkle, body::Joint::kRightAnkle, body::Joint::kLeftFoot, body::Joint::kRightFoot})
      lowest = std::min(lowest, joints[body::index(j)].y());
  }
  return lowest;
}

TEST(FloorPlacement, TheLowestSoleGoesToTheFloorAndTheFirstRootToTheOrigin) {
  const body::BodyModel body = body::BodyModel::default_body();
  Motion m = load_motion(kCmu + "02_01.bvh", body);
  ASSERT_GT(m.frames(), 100);
  // Somewhere else and below the floor, as a camera-frame root would be.
  for (Vec3f& p : m.root_positions) p += Vec3f(3.0f, -2.0f, -5.0f);
  const Motion before = m;
  const Vec3f offset = place_on_floor_at_origin(m, body);

  EXPECT_NEAR(lowest_sole_height(m, body), 0.0f, 1e-5f);
  EXPECT_NEAR(m.root_positions[0].x(), 0.0f, 1e-6f);
  EXPECT_NEAR(m.root_positions[0].z(), 0.0f, 1e-6f);
  // The pelvis of a standing adult is about a metre above its soles.
  EXPECT_GT(m.root_positions[0].y(), 0.8f);
  EXPECT_LT(m.root_positions[0].y(), 1.1f);
  for (int t = 0; t < m.frames(); ++t) {
    EXPECT_TRUE(m.root_positions[t].isApprox(before.root_positions[t] + offset, 1e-6f)) << "frame " << t;
  }
  EXPECT_EQ(m.local_rotations, before.local_rotations);
}

TEST(FloorPlacement, TheSolesLieBelowTheFootJoints) {
  const body::BodyModel body = body::BodyModel::default_body();
  Motion m = load_motion(kCmu + "02_01.bvh", body);
  place_on_floor_at_origin(m, body);
  // The foot joints (ball of the foot, ankle) stand a few centimetres above the sole, never on it.
  const float foot = lowest_foot_joint(m, body);
  EXPECT_GT(foot, 0.005f);
  EXPECT_LT(foot, 0.10f);
}

TEST(FloorPlacement, ALiftedBodyHasAHigherFloor) {
  const body::BodyModel body = body::BodyModel::default_body();
  Motion m = load_motion(kCmu + "02_01.bvh", body);
  const float floor_y = lowest_sole_height(m, body);
  for (Vec3f& p : m.root_positions) p.y() += 0.75f;
  EXPECT_NEAR(lowest_sole_height(m, body), floor_y + 0.75f, 1e-5f);
}

TEST(FloorPlacement, AnEmptyMotionIsRefusedNamingIt) {
  const body::BodyModel body = body::BodyModel::default_body();
  Motion m;
  m.source = "empty.bvh";
  try {
    place_on_floor_at_origin(m, body);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(std::string(e.what()).find("empty.bvh"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace robustcap::motion
