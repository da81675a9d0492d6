// eval::result_to_motion: the camera-frame result in the output frame. With OutputOrigin::kCamera
// the old Y-up turn, a proper rotation applied to the root only; the gravity-aligned axes map the
// camera's "down" to -Y for any tilt; and a world motion seen by a pitched and turned camera comes
// back as that world motion (turned by the camera's heading only), on the floor at the origin.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/motion/floor_placement.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::eval {
namespace {

using math::Mat3f;
using math::Vec3f;

const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";

Mat3f rot_x(float a) { return Eigen::AngleAxisf(a, Vec3f::UnitX()).toRotationMatrix(); }
Mat3f rot_y(float a) { return Eigen::AngleAxisf(a, Vec3f::UnitY()).toRotationMatrix(); }

// The world motion as a camera at `p_world_camera` with orientation camera_R_world sees it.
fusion::SequenceResult seen_by(const motion::Motion& world, const Mat3f& camera_R_world, const Vec3f& p_world_camera) {
  fusion::SequenceResult r;
  r.frames = world.frames();
  r.fps = world.fps;
  r.pose = world.local_rotations;
  r.p_camera_root.resize(static_cast<std::size_t>(r.frames));
  for (int t = 0; t < r.frames; ++t) {
    r.pose[static_cast<std::size_t>(t) * body::kNumJoints] = camera_R_world * world.frame_rotations(t)[0];
    r.p_camera_root[t] = camera_R_world * (world.root_positions[t] - p_world_camera);
  }
  return r;
}

TEST(ResultToMotion, CameraOriginTurnsTheRootYUpAndKeepsTheOtherJoints) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Mat3f world_R_camera = world_R_camera_y_up();
  EXPECT_NEAR(world_R_camera.determinant(), 1.0f, 1e-6f) << "a rotation, not a mirror";
  // Camera down (+y) is world down (-y); camera forward (+z) points away from the viewer (-z).
  EXPECT_TRUE((world_R_camera * Vec3f(0, 1, 0)).isApprox(Vec3f(0, -1, 0)));
  EXPECT_TRUE((world_R_camera * Vec3f(0, 0, 1)).isApprox(Vec3f(0, 0, -1)));
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0.0f, 0.5f);
  fusion::SequenceResult result;
  result.frames = 12;
  for (int i = 0; i < 12 * body::kNumJoints; ++i) {
    const Vec3f w(n(rng), n(rng), n(rng));
    result.pose.push_back(Eigen::AngleAxisf(w.norm(), w.normalized()).toRotationMatrix());
  }
  for (int t = 0; t < 12; ++t) result.p_camera_root.emplace_back(0.1f * t, n(rng), 3.0f + n(rng));
  const motion::Motion m = result_to_motion(result, body, {.origin = OutputOrigin::kCamera});
  ASSERT_EQ(m.frames(), 12);
  EXPECT_EQ(m.fps, 60.0);
  for (int t = 0; t < 12; ++t) {
    EXPECT_EQ(m.root_positions[t], (world_R_camera * result.p_camera_root[t]).eval());
    EXPECT_EQ(m.frame_rotations(t)[0], (world_R_camera * result.pose[t * body::kNumJoints]).eval());
    for (int j = 1; j < body::kNumJoints; ++j) EXPECT_EQ(m.frame_rotations(t)[j], result.pose[t * body::kNumJoints + j]);
  }
}

TEST(ResultToMotion, GravityAlignedAxesSendDownToMinusYForAnyTilt) {
  EXPECT_TRUE(world_R_camera_gravity_aligned(Vec3f(0, 1, 0)).isApprox(world_R_camera_y_up(), 1e-7f));
  std::mt19937 rng(11);
  std::normal_distribution<float> n(0.0f, 1.0f);
  for (int i = 0; i < 200; ++i) {
    const Vec3f g = Vec3f(n(rng), n(rng), n(rng)).normalized();
    const Mat3f R = world_R_camera_gravity_aligned(g);
    EXPECT_NEAR(R.determinant(), 1.0f, 1e-5f);
    EXPECT_TRUE((R * R.transpose()).isApprox(Mat3f::Identity(), 1e-5f));
    EXPECT_TRUE((R * g).isApprox(Vec3f(0, -1, 0), 1e-5f)) << "gravity " << g.transpose();
  }
  // A camera rolled by 90 degrees (its x along gravity) still gets horizontal X and Z.
  const Mat3f R = world_R_camera_gravity_aligned(Vec3f(1, 0, 0));
  EXPECT_TRUE((R * Vec3f(1, 0, 0)).isApprox(Vec3f(0, -1, 0), 1e-6f));
}

TEST(ResultToMotion, AWorldMotionSeenByATiltedCameraComesBackOnTheFloorAtTheOrigin) {
  const body::BodyModel body = body::BodyModel::default_body();
  motion::Motion world = motion::load_motion(kCmu + "02_01.bvh", body);
  motion::place_on_floor_at_origin(world, body);
  const Vec3f p_world_camera(0.4f, 1.3f, 3.5f);
  for (const float yaw : {0.0f, 0.6f}) {
    // Pitched down by 15 degrees, turned by `yaw` about the vertical; diag(1, -1, -1) is a camera
    // facing -Z with x along +X.
    const Mat3f camera_R_world = rot_x(0.26f) * world_R_camera_y_up() * rot_y(yaw);
    const fusion::SequenceResult result = seen_by(world, camera_R_world, p_world_camera);
    const Vec3f camera_gravity = camera_R_world * Vec3f(0, -1, 0);
    const motion::Motion out = result_to_motion(result, body, {.origin = OutputOrigin::kStart, .camera_gravity = camera_gravity});
    ASSERT_EQ(out.frames(), world.frames());
    EXPECT_NEAR(motion::lowest_sole_height(out, body), 0.0f, 1e-4f);
    // The output frame keeps the camera's heading: the world turned by yaw about Y.
    const Mat3f turn = rot_y(yaw);
    for (int t = 0; t < out.frames(); t += 17) {
      EXPECT_TRUE(out.root_positions[t].isApprox(turn * world.root_positions[t], 1e-4f))
          << "yaw " << yaw << " frame " << t << ": " << out.root_positions[t].transpose() << " vs "
          << (turn * world.root_positions[t]).transpose();
      EXPECT_TRUE(out.frame_rotations(t)[0].isApprox(turn * world.frame_rotations(t)[0], 1e-4f));
    }
    EXPECT_NEAR(out.root_positions[0].x(), 0.0f, 1e-6f);
    EXPECT_NEAR(out.root_positions[0].z(), 0.0f, 1e-6f);
  }
}

TEST(ResultToMotion, MissingRootPositionsAreRefused) {
  const body::BodyModel body = body::BodyModel::default_body();
  fusion::SequenceResult result;
  result.frames = 2;
  result.pose.assign(2 * body::kNumJoints, Mat3f::Identity());
  result.p_camera_root.assign(1, Vec3f::Zero());
  EXPECT_THROW(result_to_motion(result, body), Error);
}

TEST(OutputOrigin, ParsesItsTwoNames) {
  EXPECT_EQ(parse_output_origin("start"), OutputOrigin::kStart);
  EXPECT_EQ(parse_output_origin("camera"), OutputOrigin::kCamera);
  EXPECT_FALSE(parse_output_origin("floor").has_value());
}

}  // namespace
}  // namespace robustcap::eval
