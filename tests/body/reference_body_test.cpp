// The authors' synthetic SMPL-layout body (tests/data/body/smpl_synth.npz, copied from the
// reference outputs): it loads through the .npz loader and its mesh sites skin like their vertices.
#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <random>

#include "robustcap/body/body_model.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::body {
namespace {

namespace fs = std::filesystem;

TEST(ReferenceBody, AuthorsSyntheticModelLoads) {
  const fs::path path = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "body" / "smpl_synth.npz";
  const BodyModel body = BodyModel::load_smpl_npz(path);
  ASSERT_TRUE(body.has_mesh());
  EXPECT_EQ(body.rest_joints().size(), 24u);
  EXPECT_EQ(body.rest_vertices().size(), 6890u);
  EXPECT_EQ(body.faces().size(), 13776u);
  // The file's J[0] (printed with NumPy): the mean shape uses J directly.
  EXPECT_LT((body.pelvis_offset() - Vec3f(-0.00179199f, -0.22332764f, 0.02819824f)).norm(), 1e-6f);
  EXPECT_EQ(body.rest_joints()[0], Vec3f::Zero());

  // A posed body: the left-forearm IMU site against a hand-written skin of vertex 1961.
  std::array<Mat3f, kNumJoints> local, global;
  std::mt19937_64 rng(53);
  for (auto& R : local) R = math::random_rotation<float>({-90, 90}, {-45, 45}, {-60, 60}, rng);
  std::array<Vec3f, kNumJoints> joints;
  const Vec3f t(0.3f, 0.9f, 2.2f);
  forward_kinematics(body, local, t, global, joints);
  for (int imu : {0, 4, 5}) {
    const int v = kImuVertex[imu];
    Vec3f expected = t;
    for (int i = 0; i < kNumJoints; ++i) {
      const float w = body.skin_weights()[static_cast<std::size_t>(v) * kNumJoints + i];
      expected += w * (global[i] * (body.rest_vertices()[v] - body.rest_joints()[i]) + joints[i] - t);
    }
    EXPECT_LT((site_position(body, body.imu_sites()[imu], global, joints) - expected).norm(), 1e-5f) << imu_name(imu);
  }
}

}  // namespace
}  // namespace robustcap::body
