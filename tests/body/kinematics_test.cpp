// FK / IK / skinning / sites by property: zero pose = rest skeleton, IK inverts FK, bone FK agrees
// with full FK, rigid motions move everything rigidly, skinning is exactly spec §1.4 step 4.
#include "robustcap/body/kinematics.h"

#include <gtest/gtest.h>

#include <array>
#include <random>
#include <vector>

#include "body/synthetic_body.h"

namespace robustcap::body {
namespace {

using Pose = std::array<Mat3f, kNumJoints>;
using Points = std::array<Vec3f, kNumJoints>;

Pose identity_pose() {
  Pose pose;
  pose.fill(Mat3f::Identity());
  return pose;
}

Pose random_pose(std::mt19937_64& rng, double max_angle = 2.5) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, max_angle);
  Pose pose;
  for (auto& R : pose) {
    const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    R = math::axis_angle_to_matrix(math::Vec3f((axis * u(rng)).cast<float>()));
  }
  return pose;
}

float max_diff(const Vec3f& a, const Vec3f& b) { return (a - b).cwiseAbs().maxCoeff(); }

TEST(DefaultBody, RestSkeletonIsRootRelativeTable) {
  const BodyModel body = BodyModel::default_body();
  EXPECT_FALSE(body.has_mesh());
  EXPECT_EQ(body.rest_joints()[0], Vec3f::Zero());
  EXPECT_EQ(body.bones()[0], Vec3f::Zero());
  // body-default.md: joint 0 is (-0.0018, -0.2233, 0.0282); the left wrist is (0.6813, 0.2222, -0.0437).
  EXPECT_LT(max_diff(body.pelvis_offset(), Vec3f(-0.0018f, -0.2233f, 0.0282f)), 1e-7f);
  EXPECT_LT(max_diff(body.rest_joints()[index(Joint::kLeftWrist)] + body.pelvis_offset(),
                     Vec3f(0.6813f, 0.2222f, -0.0437f)),
            1e-6f);
  for (int i = 1; i < kNumJoints; ++i) {
    EXPECT_LT(max_diff(body.bones()[i], body.rest_joints()[i] - body.rest_joints()[kParents[i]]), 1e-7f);
  }
  // "Head joint to foot joint: about 1.50 m".
  EXPECT_NEAR(body.height(), 0.3527f + 1.1437f, 1e-5f);
  // hip->knee + knee->ankle + ankle->foot, averaged over both legs: about 0.85 m.
  const float left = (body.rest_joints()[4] - body.rest_joints()[1]).norm() +
                     (body.rest_joints()[7] - body.rest_joints()[4]).norm() +
                     (body.rest_joints()[10] - body.rest_joints()[7]).norm();
  const float right = (body.rest_joints()[5] - body.rest_joints()[2]).norm() +
                      (body.rest_joints()[8] - body.rest_joints()[5]).norm() +
                      (body.rest_joints()[11] - body.rest_joints()[8]).norm();
  EXPECT_NEAR(body.leg_length(), 0.5f * (left + right), 1e-6f);
  EXPECT_GT(body.leg_length(), 0.8f);
  EXPECT_LT(body.leg_length(), 0.95f);
}

TEST(Names, JointsImusLandmarks) {
  EXPECT_EQ(joint_name(0), "pelvis");
  EXPECT_EQ(joint_name(index(Joint::kRightHand)), "right_hand");
  EXPECT_EQ(joint_name(15), "head");
  EXPECT_EQ(joint_name(24), "unknown");
  EXPECT_EQ(imu_name(kRootImu), "pelvis");
  EXPECT_EQ(imu_name(0), "left_forearm");
  EXPECT_EQ(landmark_name(0), "nose");
  EXPECT_EQ(landmark_name(32), "right_foot_index");
  EXPECT_EQ(landmark_name(-1), "unknown");
}

TEST(ForwardKinematics, ZeroPoseGivesRestJointsPlusRoot) {
  const BodyModel body = BodyModel::default_body();
  const Pose local = identity_pose();
  Pose global;
  Points joints;
  const Vec3f root(0.3f, 1.1f, -2.0f);
  forward_kinematics(body, local, root, global, joints);
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_LT(max_diff(joints[i], body.rest_joints()[i] + root), 1e-6f) << joint_name(i);
    EXPECT_EQ(global[i], Mat3f::Identity());
  }
}

TEST(ForwardKinematics, IkInvertsFkAndBonesKeepTheirLengths) {
  const BodyModel body = BodyModel::default_body();
  std::mt19937_64 rng(31);
  for (int trial = 0; trial < 50; ++trial) {
    const Pose local = random_pose(rng);
    Pose global, global_rot, local_back;
    Points joints, bone_joints;
    const Vec3f root(0.1f * trial, -0.5f, 2.0f);
    forward_kinematics(body, local, root, global, joints);
    forward_kinematics_rotations(local, global_rot);
    inverse_kinematics_rotations(global, local_back);
    bone_forward_kinematics(body, global, bone_joints);
    for (int i = 0; i < kNumJoints; ++i) {
      EXPECT_LT((global_rot[i] - global[i]).cwiseAbs().maxCoeff(), 1e-6f);
      EXPECT_LT((local_back[i] - local[i]).cwiseAbs().maxCoeff(), 1e-5f) << joint_name(i);
      // Bone FK (spec §1.6) = full FK without the root translation.
      EXPECT_LT(max_diff(bone_joints[i], joints[i] - root), 1e-5f) << joint_name(i);
      if (i > 0) {
        EXPECT_NEAR((joints[i] - joints[kParents[i]]).norm(), body.bones()[i].norm(), 1e-5f);
        // The parent's global rotation carries the child's bone.
        EXPECT_LT(max_diff(joints[i] - joints[kParents[i]], global[kParents[i]] * body.bones()[i]), 1e-5f);
      }
    }
    EXPECT_EQ(joints[0], root);
    EXPECT_EQ(global[0], local[0]);
  }
}

TEST(Sites, BuiltInSitesFollowTheirJointsRigidly) {
  const BodyModel body = BodyModel::default_body();
  std::mt19937_64 rng(37);
  const Pose local = random_pose(rng);
  Pose global;
  Points joints;
  forward_kinematics(body, local, Vec3f(1, 2, 3), global, joints);
  std::array<Vec3f, kNumImus> imus;
  imu_positions(body, global, joints, imus);
  for (int i = 0; i < kNumImus; ++i) {
    const Site& site = body.imu_sites()[i];
    EXPECT_EQ(site.vertex, -1);
    const Vec3f expected = joints[site.joint] + global[site.joint] * site.rest_offset;
    EXPECT_LT(max_diff(imus[i], expected), 1e-6f);
    // The site keeps its distance to its joint whatever the pose.
    EXPECT_NEAR((imus[i] - joints[site.joint]).norm(), site.rest_offset.norm(), 1e-6f);
  }
  // Every built-in IMU site rides on the joint whose global rotation is that IMU's orientation.
  for (int i = 0; i < kNumImus; ++i) EXPECT_EQ(body.imu_sites()[i].joint, kImuJoint[i]) << imu_name(i);
}

TEST(Sites, LandmarkOverridesAreExactJoints) {
  const BodyModel body = BodyModel::default_body();
  std::mt19937_64 rng(41);
  const Pose local = random_pose(rng);
  Pose global;
  Points joints;
  forward_kinematics(body, local, Vec3f(-1, 0.5f, 4), global, joints);
  std::array<Vec3f, kNumLandmarks> synced, raw;
  landmark_positions(body, global, joints, synced);
  raw_landmark_positions(body, global, joints, raw);
  const std::array<std::pair<int, int>, 12> overrides = {{{11, 16}, {12, 17}, {13, 18}, {14, 19}, {15, 20}, {16, 21},
                                                          {23, 1}, {24, 2}, {25, 4}, {26, 5}, {27, 7}, {28, 8}}};
  int overridden = 0;
  for (const auto& [landmark, joint] : overrides) {
    EXPECT_EQ(synced[landmark], joints[joint]) << landmark_name(landmark);
    EXPECT_NE(raw[landmark], joints[joint]) << landmark_name(landmark);
    ++overridden;
  }
  for (int i = 0; i < kNumLandmarks; ++i) {
    if (kLandmarkJointOverride[i] < 0) {
      EXPECT_EQ(synced[i], raw[i]) << landmark_name(i);
    }
  }
  EXPECT_EQ(overridden, 12);
}

TEST(Sites, BuiltInPlacementIsAnatomical) {
  // The documented placements (docs/body-sites.md) in the rest pose: Y up, +X the subject's left,
  // +Z forward.
  const BodyModel body = BodyModel::default_body();
  const auto& J = body.rest_joints();
  auto imu = [&](Imu i) { return body.imu_sites()[static_cast<int>(i)].rest_position; };
  auto mark = [&](int i) { return body.landmark_sites()[i].rest_position; };
  const Vec3f lw = J[index(Joint::kLeftWrist)], le = J[index(Joint::kLeftElbow)];
  // Forearm IMU: between elbow and wrist, within 10 cm of the wrist, on the back (up, palms down).
  EXPECT_GT(imu(Imu::kLeftForearm).x(), le.x());
  EXPECT_LT(imu(Imu::kLeftForearm).x(), lw.x());
  EXPECT_LT(lw.x() - imu(Imu::kLeftForearm).x(), 0.1f);
  EXPECT_GT(imu(Imu::kLeftForearm).y(), lw.y());
  EXPECT_LT(imu(Imu::kRightForearm).x(), J[index(Joint::kRightElbow)].x());
  // Knee IMUs below the knee joint and in front of it; head IMU above the head joint; pelvis IMU behind.
  EXPECT_LT(imu(Imu::kLeftLowerLeg).y(), J[index(Joint::kLeftKnee)].y());
  EXPECT_GT(imu(Imu::kLeftLowerLeg).z(), J[index(Joint::kLeftKnee)].z() + 0.03f);
  EXPECT_GT(imu(Imu::kHead).y(), J[index(Joint::kHead)].y() + 0.1f);
  EXPECT_LT(imu(Imu::kPelvis).z(), J[0].z() - 0.05f);
  // Face: nose in front of the head joint, left features at +X, right at -X, ears wider than eyes.
  const Vec3f head = J[index(Joint::kHead)];
  EXPECT_GT(mark(0).z(), head.z() + 0.05f);
  for (int left : {1, 2, 3, 7, 9}) EXPECT_GT(mark(left).x(), head.x()) << landmark_name(left);
  for (int right : {4, 5, 6, 8, 10}) EXPECT_LT(mark(right).x(), head.x()) << landmark_name(right);
  EXPECT_GT(mark(7).x() - mark(8).x(), mark(3).x() - mark(6).x());
  EXPECT_GT(mark(2).y(), mark(0).y());  // eyes above the nose tip
  EXPECT_LT(mark(9).y(), mark(0).y());  // mouth below it
  // Heels behind and below the ankles; foot index ahead of the foot joint.
  for (auto [heel, ankle] : {std::pair{29, Joint::kLeftAnkle}, std::pair{30, Joint::kRightAnkle}}) {
    EXPECT_LT(mark(heel).z(), J[index(ankle)].z());
    EXPECT_LT(mark(heel).y(), J[index(ankle)].y());
  }
  EXPECT_GT(mark(31).z(), J[index(Joint::kLeftFoot)].z());
  EXPECT_GT(mark(32).z(), J[index(Joint::kRightFoot)].z());
  // Hand landmarks beyond the wrist.
  for (int i : {17, 19, 21}) EXPECT_GT(mark(i).x(), lw.x()) << landmark_name(i);
  for (int i : {18, 20, 22}) EXPECT_LT(mark(i).x(), J[index(Joint::kRightWrist)].x()) << landmark_name(i);
  // Knee landmarks and knee IMUs are the same SMPL vertices (1176, 4662), so the same sites.
  EXPECT_EQ(mark(25), imu(Imu::kLeftLowerLeg));
  EXPECT_EQ(mark(26), imu(Imu::kRightLowerLeg));
}

// Spec §1.4 step 4 written out densely, in double: vertex = sum_i w_i (R_i (V - J_i) + p_i) + t.
Vec3f reference_skin(const BodyModel& body, int v, const Pose& global, const Points& joints) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const Eigen::Vector3d t = joints[0].cast<double>();
  for (int i = 0; i < kNumJoints; ++i) {
    const double w = body.skin_weights()[static_cast<std::size_t>(v) * kNumJoints + i];
    const Eigen::Matrix3d R = global[i].cast<double>();
    sum += w * (R * (body.rest_vertices()[v] - body.rest_joints()[i]).cast<double>() + (joints[i].cast<double>() - t));
  }
  return (sum + t).cast<float>();
}

TEST(Skinning, RigidRootMotionMovesEveryVertexRigidly) {
  const BodyModel body = testing::build_model(testing::make_synthetic_smpl(3));
  ASSERT_TRUE(body.has_mesh());
  Pose local = identity_pose();
  local[0] = math::axis_angle_to_matrix(math::Vec3f(0.4f, -1.2f, 0.7f));
  const Vec3f t(0.5f, 1.0f, 3.0f);
  Pose global;
  Points joints;
  forward_kinematics(body, local, t, global, joints);
  std::vector<Vec3f> vertices(body.rest_vertices().size());
  skin_vertices(body, global, joints, vertices);
  for (std::size_t v = 0; v < vertices.size(); ++v) {
    ASSERT_LT(max_diff(vertices[v], local[0] * body.rest_vertices()[v] + t), 2e-6f) << "vertex " << v;
  }
  // Distances between vertices are preserved.
  EXPECT_NEAR((vertices[10] - vertices[5000]).norm(), (body.rest_vertices()[10] - body.rest_vertices()[5000]).norm(),
              1e-5f);
}

TEST(Skinning, MatchesSpecFormulaUnderRandomPoses) {
  for (float weight_scale : {1.0f, 0.8f}) {
    // 0.8: weights that do not sum to 1 still follow the formula, with t added once.
    const BodyModel body = testing::build_model(testing::make_synthetic_smpl(5, weight_scale));
    std::mt19937_64 rng(43);
    for (int trial = 0; trial < 3; ++trial) {
      const Pose local = random_pose(rng);
      Pose global;
      Points joints;
      forward_kinematics(body, local, Vec3f(0.2f, -0.3f, 2.5f), global, joints);
      std::vector<Vec3f> vertices(body.rest_vertices().size());
      skin_vertices(body, global, joints, vertices);
      for (std::size_t v = 0; v < vertices.size(); v += 7) {
        ASSERT_LT(max_diff(vertices[v], reference_skin(body, static_cast<int>(v), global, joints)), 1e-5f)
            << "vertex " << v << " scale " << weight_scale;
      }
      // Mesh sites are the same skin of their vertex.
      for (int i = 0; i < kNumImus; ++i) {
        const Site& site = body.imu_sites()[i];
        EXPECT_EQ(site.vertex, kImuVertex[i]);
        EXPECT_LT(max_diff(site_position(body, site, global, joints), vertices[site.vertex]), 1e-5f);
      }
      std::array<Vec3f, kNumLandmarks> raw;
      raw_landmark_positions(body, global, joints, raw);
      for (int i = 0; i < kNumLandmarks; ++i) {
        EXPECT_LT(max_diff(raw[i], vertices[kLandmarkVertex[i]]), 1e-5f) << landmark_name(i);
      }
    }
  }
}

TEST(Skinning, SingleJointVertexFollowsItsJoint) {
  const testing::SyntheticSmpl s = testing::make_synthetic_smpl(9);
  const BodyModel body = testing::build_model(s);
  std::mt19937_64 rng(47);
  const Pose local = random_pose(rng);
  Pose global;
  Points joints;
  forward_kinematics(body, local, Vec3f(0, 0, 0), global, joints);
  std::vector<Vec3f> vertices(body.rest_vertices().size());
  skin_vertices(body, global, joints, vertices);
  int checked = 0;
  for (int v = 0; v < kNumSmplVertices; ++v) {
    const auto& sparse = body.sparse_skin_weights();
    if (sparse.row_begin[v + 1] - sparse.row_begin[v] != 1) continue;
    const int j = sparse.joint[sparse.row_begin[v]];
    const Vec3f expected = joints[j] + global[j] * (body.rest_vertices()[v] - body.rest_joints()[j]);
    ASSERT_LT(max_diff(vertices[v], expected), 1e-5f);
    ++checked;
  }
  EXPECT_GT(checked, 3000);
}

}  // namespace
}  // namespace robustcap::body
