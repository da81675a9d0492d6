// The live output frame (output_frame.h) on a known world motion seen by a tilted, turned camera:
// the placed motion is the world motion turned about the vertical and shifted, never otherwise
// changed; the first frame's lowest sole lands on y = 0 and its root on the horizontal origin;
// --face-forward turns the start to +Z; on the ground the floor follows the soles (a vertical offset
// of the estimator's translation is gone within a second), in the air it stays (a jump shows); the
// clock follows the readings' timestamps; frame 0 starts afresh; placing a pose allocates nothing.
#include "robustcap/live/output_frame.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/math/rotation.h"
#include "robustcap/motion/floor_placement.h"
#include "robustcap/synth/procedural_motion.h"
#include "support/alloc_counter.h"

namespace robustcap::live {
namespace {

constexpr float kPi = 3.14159265358979f;

// A world motion (Y up) seen by a camera pitched down and turned: the camera-frame poses the
// estimator would output if it were exact, the camera's gravity and the world truth.
struct Seen {
  motion::Motion world;
  std::vector<PoseFrame> frames;
  Vec3f camera_gravity;
  Mat3f camera_R_world;
  Vec3f camera_t_world;
};
Seen seen_walk(float pitch_deg, float yaw_deg, int n_frames = 180) {
  Seen s;
  synth::WalkOptions wo;
  wo.frames = n_frames;
  s.world = synth::make_walking_motion(wo);
  // OpenCV axes (y down, z forward) from Y-up ones, then the tilt and the turn.
  const Mat3f cv_R_yup = Vec3f(1.0f, -1.0f, -1.0f).asDiagonal();
  s.camera_R_world = math::axis_angle_to_matrix(Vec3f(pitch_deg * kPi / 180.0f, 0, 0)) * cv_R_yup *
                     math::axis_angle_to_matrix(Vec3f(0, yaw_deg * kPi / 180.0f, 0));
  s.camera_t_world = Vec3f(0.3f, 1.1f, 4.0f);
  s.camera_gravity = s.camera_R_world * Vec3f(0, -1, 0);
  for (int t = 0; t < s.world.frames(); ++t) {
    PoseFrame f;
    f.frame = static_cast<std::uint64_t>(t);
    f.t_ns = 5'000'000'000 + static_cast<std::int64_t>(t) * 16'666'667;
    for (int j = 0; j < body::kNumJoints; ++j) f.local_rotations[j] = s.world.frame_rotations(t)[j];
    f.local_rotations[0] = s.camera_R_world * f.local_rotations[0];
    f.p_camera_root = s.camera_R_world * s.world.root_positions[t] + s.camera_t_world;
    s.frames.push_back(f);
  }
  return s;
}

// The lowest sole of frame t of the world truth.
float sole_height(const motion::Motion& m, const body::BodyModel& body, int t) {
  std::array<Mat3f, body::kNumJoints> global;
  std::array<Vec3f, body::kNumJoints> joints;
  body::forward_kinematics(body, std::span<const Mat3f>(m.frame_rotations(t), body::kNumJoints), m.root_positions[t],
                           global, joints);
  return motion::lowest_sole_height(body, global, joints, Vec3f::UnitY());
}

float heading(const Mat3f& world_R_root) { return std::atan2(world_R_root(0, 2), world_R_root(2, 2)); }

class OutputFrameOnATiltedCamera : public ::testing::TestWithParam<float> {};

TEST_P(OutputFrameOnATiltedCamera, PlacesTheWorldMotionTurnedAboutTheVerticalOnTheFloorAtTheOrigin) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Seen s = seen_walk(15.0f, GetParam());
  OutputFrame frame(body);
  const float floor = sole_height(s.world, body, 0);  // no contact reported: the first frame's floor stays
  Mat3f turn = Mat3f::Identity();
  for (std::size_t t = 0; t < s.frames.size(); ++t) {
    PlacedPose placed;
    frame.place(s.frames[t], s.camera_gravity, placed);
    const Mat3f& world_R_root = s.world.frame_rotations(static_cast<int>(t))[0];
    if (t == 0) {
      turn = placed.world_R_root * world_R_root.transpose();
      EXPECT_NEAR(turn(1, 1), 1.0f, 1e-5f) << "a turn about the vertical only";
    }
    // Rigid: one turn for the whole take, and the root moved from the first frame's on the floor.
    EXPECT_LT((placed.world_R_root - turn * world_R_root).cwiseAbs().maxCoeff(), 1e-5f) << "frame " << t;
    const Vec3f& p = s.world.root_positions[t];
    const Vec3f& p0 = s.world.root_positions[0];
    const Vec3f expected = turn * Vec3f(p.x() - p0.x(), 0.0f, p.z() - p0.z()) + Vec3f(0.0f, p.y() - floor, 0.0f);
    EXPECT_LT((placed.p_world_root - expected).norm(), 1e-4f) << "frame " << t;
    EXPECT_NEAR(placed.floor_y, floor + s.camera_t_world.dot(s.camera_R_world * Vec3f(0, 1, 0)), 1e-4f) << "frame " << t;
    EXPECT_NEAR(placed.time_s, static_cast<double>(t) * 0.016666667, 1e-6) << "frame " << t;
  }
  // The heading is the camera's: the world turned by the camera's yaw (X = the camera's x made
  // horizontal), whatever its pitch.
  EXPECT_NEAR(std::remainder(heading(turn) - GetParam() * kPi / 180.0f, 2 * kPi), 0.0f, 1e-4f);
}

INSTANTIATE_TEST_SUITE_P(CameraYaw, OutputFrameOnATiltedCamera, ::testing::Values(0.0f, 34.0f, -120.0f));

TEST(OutputFrame, FaceForwardTurnsTheFirstFrameToPlusZ) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Seen s = seen_walk(20.0f, 70.0f);
  OutputFrameOptions o;
  o.face_forward = true;
  OutputFrame frame(body, o);
  PlacedPose first, later;
  frame.place(s.frames[0], s.camera_gravity, first);
  EXPECT_NEAR(heading(first.world_R_root), 0.0f, 1e-5f);
  EXPECT_LT(std::hypot(first.p_world_root.x(), first.p_world_root.z()), 1e-5f);
  // Later frames keep the first frame's turn: the walk's own turning shows.
  for (std::size_t t = 1; t < s.frames.size(); ++t) frame.place(s.frames[t], s.camera_gravity, later);
  const float world_turn = heading(s.world.frame_rotations(s.world.frames() - 1)[0]) - heading(s.world.frame_rotations(0)[0]);
  EXPECT_NEAR(std::remainder(heading(later.world_R_root) - world_turn, 2 * kPi), 0.0f, 1e-4f);
}

TEST(OutputFrame, OnTheGroundTheFloorFollowsTheSolesInTheAirItStays) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Seen s = seen_walk(10.0f, -25.0f, 240);
  const Vec3f up_camera = s.camera_R_world * Vec3f(0, 1, 0);
  // The placed lowest sole per frame: the walk as seen, or with the estimator's translation settling
  // 8 cm upwards at frame 60 (a foot on the ground) and the body 30 cm up from frame 150 to 179
  // with no foot on the ground (a jump). Both report the same contacts.
  OutputFrameOptions o;
  o.floor_follow_s = 0.25;  // 15 frames
  const auto placed_soles = [&](bool offsets) {
    OutputFrame frame(body, o);
    std::vector<float> soles;
    for (std::size_t t = 0; t < s.frames.size(); ++t) {
      PoseFrame f = s.frames[t];
      const bool jump = t >= 150 && t < 180;
      const float lift = offsets ? (t >= 60 ? 0.08f : 0.0f) + (jump ? 0.30f : 0.0f) : 0.0f;
      f.p_camera_root += lift * up_camera;
      f.contact = jump ? std::array<float, 2>{0.1f, 0.2f} : std::array<float, 2>{0.9f, 0.3f};
      PlacedPose placed;
      frame.place(f, s.camera_gravity, placed);
      // The truth's sole relative to its root, put under the placed root.
      const int k = static_cast<int>(t);
      soles.push_back(sole_height(s.world, body, k) - s.world.root_positions[t].y() + placed.p_world_root.y());
    }
    return soles;
  };
  const std::vector<float> plain = placed_soles(false), moved = placed_soles(true);
  EXPECT_NEAR(plain[0], 0.0f, 1e-5f);
  for (std::size_t t = 0; t < plain.size(); ++t) EXPECT_LT(std::abs(plain[t]), 0.05f) << "frame " << t;
  // The settle shows at first, then the floor follows it away: 8 cm * exp(-51 / 15) < 3 mm.
  EXPECT_GT(moved[61] - plain[61], 0.07f);
  for (std::size_t t = 111; t < 150; ++t) EXPECT_NEAR(moved[t], plain[t], 0.003f) << "frame " << t;
  // In the air the floor stays where it was: the jump is 30 cm high.
  for (std::size_t t = 150; t < 180; ++t) EXPECT_NEAR(moved[t] - plain[t], 0.30f, 0.003f) << "frame " << t;
  for (std::size_t t = 180; t < 240; ++t) EXPECT_NEAR(moved[t], plain[t], 0.003f) << "frame " << t;
}

TEST(OutputFrame, FrameZeroStartsAfreshAndUnstampedReadingsCountFramesAt60Hz) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Seen s = seen_walk(15.0f, 0.0f);
  OutputFrame frame(body);
  PlacedPose placed;
  for (int t = 0; t < 100; ++t) frame.place(s.frames[t], s.camera_gravity, placed);
  // The subject restarts (a new calibration) at the take's frame 100, without timestamps.
  for (int t = 100; t < 120; ++t) {
    PoseFrame f = s.frames[t];
    f.frame = static_cast<std::uint64_t>(t - 100);
    f.t_ns = 0;
    frame.place(f, s.camera_gravity, placed);
    EXPECT_NEAR(placed.time_s, (t - 100) / 60.0, 1e-9);
    if (t == 100) {
      EXPECT_LT(std::hypot(placed.p_world_root.x(), placed.p_world_root.z()), 1e-5f);
    }
  }
}

TEST(OutputFrame, PlacingAPoseAllocatesNothing) {
  const body::BodyModel body = body::BodyModel::default_body();
  const Seen s = seen_walk(15.0f, 10.0f, 90);
  OutputFrame frame(body);
  PlacedPose placed;
  test::AllocationCounter counter;
  for (std::size_t t = 0; t < s.frames.size(); ++t) {
    PoseFrame f = s.frames[t];
    f.contact = {t % 2 ? 0.9f : 0.1f, 0.0f};
    frame.place(f, s.camera_gravity, placed);
  }
  EXPECT_EQ(counter.allocations(), 0);
}

TEST(OutputFrame, RefusesOptionsOutOfRange) {
  for (double follow : {0.0, -1.0, std::nan("")}) {
    OutputFrameOptions o;
    o.floor_follow_s = follow;
    EXPECT_THROW(o.validate(), Error) << follow;
  }
  OutputFrameOptions o;
  o.contact_threshold = 1.5f;
  EXPECT_THROW(o.validate(), Error);
}

}  // namespace
}  // namespace robustcap::live
