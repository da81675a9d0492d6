// The SMPL .npz loader (body-default.md §2, spec §1.1-1.3) on synthetic models written in the test,
// its named errors, and the authors' synthetic body fixture.
#include "robustcap/body/body_model.h"

#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "body/synthetic_body.h"
#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::body {
namespace {

namespace fs = std::filesystem;

class SmplLoaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("robustcap_body_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    smpl_ = testing::make_synthetic_smpl(11);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path write(const io::NpzFile& npz, const std::string& name = "model.npz") {
    const fs::path path = dir_ / name;
    io::write_npz(path, npz, /*compress=*/false);
    return path;
  }

  // Expects load_smpl_npz to throw `kind` with every fragment in its message.
  void expect_error(const io::NpzFile& npz, ErrorKind kind, std::initializer_list<std::string> fragments,
                    std::span<const float> betas = {}) {
    const fs::path path = write(npz);
    try {
      BodyModel::load_smpl_npz(path, betas);
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), kind) << e.what();
      for (const auto& fragment : fragments) EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  }

  fs::path dir_;
  testing::SyntheticSmpl smpl_;
};

TEST_F(SmplLoaderTest, MeanShapeUsesTheFilesJAndCentresOnJoint0) {
  const BodyModel body = BodyModel::load_smpl_npz(write(testing::make_npz(smpl_)));
  EXPECT_EQ(body.name(), "model.npz");
  ASSERT_TRUE(body.has_mesh());
  ASSERT_EQ(body.rest_vertices().size(), static_cast<std::size_t>(kNumSmplVertices));
  EXPECT_EQ(body.pelvis_offset(), smpl_.joints[0]);
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_LT((body.rest_joints()[i] - (smpl_.joints[i] - smpl_.joints[0])).norm(), 1e-6f) << joint_name(i);
  }
  EXPECT_EQ(body.rest_joints()[0], Vec3f::Zero());
  for (int v : {0, 1, 3000, 6889}) {
    const Vec3f expected = Vec3f(smpl_.v_template[v * 3], smpl_.v_template[v * 3 + 1], smpl_.v_template[v * 3 + 2]) -
                           smpl_.joints[0];
    EXPECT_LT((body.rest_vertices()[v] - expected).norm(), 1e-6f);
  }
  EXPECT_EQ(body.skin_weights(), smpl_.weights);
  ASSERT_EQ(body.faces().size(), smpl_.faces.size() / 3);
  EXPECT_EQ(body.faces()[5][2], smpl_.faces[17]);
  // Sites are the listed vertices with their non-zero weights.
  for (int i = 0; i < kNumImus; ++i) {
    const Site& site = body.imu_sites()[i];
    EXPECT_EQ(site.vertex, kImuVertex[i]);
    EXPECT_EQ(site.rest_position, body.rest_vertices()[kImuVertex[i]]);
    float sum = 0;
    for (const auto& [joint, w] : site.weights) {
      EXPECT_NE(w, 0.0f);
      EXPECT_EQ(w, smpl_.weights[static_cast<std::size_t>(kImuVertex[i]) * kNumJoints + joint]);
      sum += w;
    }
    EXPECT_NEAR(sum, 1.0f, 1e-6f);
  }
  for (int i = 0; i < kNumLandmarks; ++i) EXPECT_EQ(body.landmark_sites()[i].vertex, kLandmarkVertex[i]);
}

// J = J_regressor V in double, for checking the loader.
std::array<Eigen::Vector3d, kNumJoints> regress(const testing::SyntheticSmpl& s, const std::vector<double>& V) {
  std::array<Eigen::Vector3d, kNumJoints> J;
  for (int i = 0; i < kNumJoints; ++i) {
    J[i].setZero();
    for (int v = 0; v < kNumSmplVertices; ++v) {
      const double w = s.j_regressor[static_cast<std::size_t>(i) * kNumSmplVertices + v];
      J[i] += w * Eigen::Vector3d(V[v * 3], V[v * 3 + 1], V[v * 3 + 2]);
    }
  }
  return J;
}

TEST_F(SmplLoaderTest, WithoutJTheJointsAreRegressed) {
  const BodyModel body = BodyModel::load_smpl_npz(write(testing::make_npz(smpl_, /*with_j=*/false)));
  const std::vector<double> V(smpl_.v_template.begin(), smpl_.v_template.end());
  const auto J = regress(smpl_, V);
  EXPECT_LT((body.pelvis_offset().cast<double>() - J[0]).norm(), 1e-6);
  double differs_from_file_j = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_LT((body.rest_joints()[i].cast<double>() - (J[i] - J[0])).norm(), 1e-6) << joint_name(i);
    differs_from_file_j = std::max(differs_from_file_j, (J[i] - smpl_.joints[i].cast<double>()).norm());
  }
  EXPECT_GT(differs_from_file_j, 1e-3);  // the two paths are distinguishable with this fixture
}

TEST_F(SmplLoaderTest, BetasShapeTheVerticesAndTheRegressedJoints) {
  const std::array<float, 3> betas = {1.5f, -2.0f, 0.7f};
  const BodyModel body = BodyModel::load_smpl_npz(write(testing::make_npz(smpl_)), betas);
  std::vector<double> V(smpl_.v_template.begin(), smpl_.v_template.end());
  for (std::size_t vc = 0; vc < V.size(); ++vc) {
    for (int k = 0; k < 3; ++k) V[vc] += static_cast<double>(smpl_.shapedirs[vc * 10 + k]) * betas[k];
  }
  const auto J = regress(smpl_, V);
  EXPECT_LT((body.pelvis_offset().cast<double>() - J[0]).norm(), 1e-5);
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_LT((body.rest_joints()[i].cast<double>() - (J[i] - J[0])).norm(), 1e-5) << joint_name(i);
  }
  for (int v : {0, 777, 6889}) {
    const Eigen::Vector3d expected = Eigen::Vector3d(V[v * 3], V[v * 3 + 1], V[v * 3 + 2]) - J[0];
    EXPECT_LT((body.rest_vertices()[v].cast<double>() - expected).norm(), 1e-5);
  }
}

TEST_F(SmplLoaderTest, WrongShapesGiveNamedErrors) {
  io::NpzFile npz = testing::make_npz(smpl_);
  npz.set("J_regressor", io::NpyArray::from_f32({24, 100}, std::vector<float>(2400, 0.0f)));
  expect_error(npz, ErrorKind::kShape, {"J_regressor is [24,100], expected [24,6890]"});

  npz = testing::make_npz(smpl_);
  npz.set("v_template", io::NpyArray::from_f32({6890, 2}, std::vector<float>(6890 * 2, 0.0f)));
  expect_error(npz, ErrorKind::kShape, {"v_template", "[6890,2]"});

  npz = testing::make_npz(smpl_);
  npz.set("weights", io::NpyArray::from_f32({6890, 23}, std::vector<float>(6890 * 23, 0.0f)));
  expect_error(npz, ErrorKind::kShape, {"weights", "[6890,23]"});

  npz = testing::make_npz(smpl_);
  npz.set("shapedirs", io::NpyArray::from_f32({6890, 30}, std::vector<float>(6890 * 30, 0.0f)));
  expect_error(npz, ErrorKind::kShape, {"shapedirs", "[6890,30]"});

  npz = testing::make_npz(smpl_);
  npz.set("J", io::NpyArray::from_f32({23, 3}, std::vector<float>(69, 0.0f)));
  expect_error(npz, ErrorKind::kShape, {"J is [23,3]"});

  npz = testing::make_npz(smpl_);
  npz.set("kintree_table", io::NpyArray::from_i64({24}, std::vector<std::int64_t>(24, 0)));
  expect_error(npz, ErrorKind::kShape, {"kintree_table"});

  npz = testing::make_npz(smpl_);
  npz.set("posedirs", io::NpyArray::from_f32({6890, 3, 2}, std::vector<float>(6890 * 6, 0.0f)));
  expect_error(npz, ErrorKind::kShape, {"posedirs", "[6890,3,2]"});

  npz = testing::make_npz(smpl_);
  npz.set("f", io::NpyArray::from_i32({4, 4}, std::vector<std::int32_t>(16, 0)));
  expect_error(npz, ErrorKind::kShape, {"f is [4,4]"});
}

TEST_F(SmplLoaderTest, MissingKeysGiveNamedErrors) {
  for (const char* key : {"v_template", "J_regressor", "weights", "shapedirs", "f", "kintree_table"}) {
    const io::NpzFile full = testing::make_npz(smpl_);
    io::NpzFile npz(full.source());
    for (const auto& [name, array] : full.entries()) {
      if (name != key) npz.set(name, array);
    }
    expect_error(npz, ErrorKind::kMissing, {std::string("'") + key + "'"});
  }
}

TEST_F(SmplLoaderTest, BadValuesGiveNamedErrors) {
  io::NpzFile npz = testing::make_npz(smpl_);
  std::vector<std::int64_t> kintree(48);
  for (int i = 0; i < 24; ++i) kintree[i] = i == 0 ? -1 : kParents[i];
  kintree[5] = 3;  // right knee attached to spine1
  npz.set("kintree_table", io::NpyArray::from_i64({2, 24}, kintree));
  expect_error(npz, ErrorKind::kValue, {"kintree_table", "joint 5", "parent 3, expected 2"});

  npz = testing::make_npz(smpl_);
  std::vector<std::int32_t> faces = smpl_.faces;
  faces[7] = 6890;
  npz.set("f", io::NpyArray::from_i32({static_cast<std::int64_t>(faces.size() / 3), 3}, faces));
  expect_error(npz, ErrorKind::kValue, {"f face 2", "6890"});

  npz = testing::make_npz(smpl_);
  std::vector<float> v = smpl_.v_template;
  v[100] = std::numeric_limits<float>::quiet_NaN();
  npz.set("v_template", io::NpyArray::from_f32({6890, 3}, v));
  expect_error(npz, ErrorKind::kValue, {"v_template element 100"});

  const std::vector<float> too_many(11, 0.1f);
  expect_error(testing::make_npz(smpl_), ErrorKind::kShape, {"11 betas", "at most 10"}, too_many);

  const std::array<float, 2> not_finite = {0.0f, std::numeric_limits<float>::infinity()};
  expect_error(testing::make_npz(smpl_), ErrorKind::kValue, {"betas[1]"}, not_finite);
}

TEST_F(SmplLoaderTest, MissingFileIsAnError) {
  EXPECT_THROW(BodyModel::load_smpl_npz(dir_ / "absent.npz"), Error);
}

}  // namespace
}  // namespace robustcap::body
