// The refinement's derivatives (src/refine/objective.h): every residual block's Jacobian, from
// Ceres' automatic differentiation (or the prior's analytic one), against central finite
// differences of the same block, on random poses of the built-in body and of a skinned mesh body.
#include <gtest/gtest.h>

#include <random>

#include "refine/objective.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::refine {
namespace {

using detail::kPoseParams;

struct Params {
  std::vector<double> axis_angles = std::vector<double>(kPoseParams);
  std::vector<double> root = std::vector<double>(3);
};

Params random_params(std::mt19937_64& rng) {
  std::normal_distribution<double> angle(0.0, 0.35);
  Params p;
  for (auto& a : p.axis_angles) a = angle(rng);
  p.root = {0.1 + 0.1 * angle(rng), -0.2 + 0.1 * angle(rng), 3.2};
  return p;
}

detail::FrameData random_frame(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> px(200.0, 800.0), conf(0.0, 1.0), rel(-0.5, 0.5);
  detail::FrameData f;
  for (auto& k : f.keypoints_px) k = px(rng);
  for (int n = 0; n < body::kNumLandmarks; ++n) f.confidence[static_cast<std::size_t>(n)] = n % 7 == 3 ? 0.0 : conf(rng);
  for (auto& r : f.target_relative) r = rel(rng);
  for (int i = 0; i < body::kNumImus; ++i) {
    const math::Vec3d aa(rel(rng), rel(rng), rel(rng));
    const math::Mat3d R = math::axis_angle_to_matrix(aa);
    for (int k = 0; k < 9; ++k) f.imu_R[static_cast<std::size_t>(9 * i + k)] = R(k / 3, k % 3);
  }
  f.any_landmark = true;
  return f;
}

math::Mat3d camera_K() {
  math::Mat3d K = math::Mat3d::Identity();
  K(0, 0) = 1000;
  K(1, 1) = 990;
  K(0, 2) = 480;
  K(1, 2) = 270;
  return K;
}

// Largest |analytic - numeric| relative to max(1, |numeric|) over every Jacobian entry.
double jacobian_error(const ceres::CostFunction& cost, std::vector<std::vector<double>*> blocks) {
  const int residuals = cost.num_residuals();
  const auto& sizes = cost.parameter_block_sizes();
  std::vector<const double*> params;
  for (auto* b : blocks) params.push_back(b->data());
  std::vector<std::vector<double>> jac(blocks.size());
  std::vector<double*> jac_ptr;
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    jac[b].assign(static_cast<std::size_t>(residuals * sizes[b]), 0.0);
    jac_ptr.push_back(jac[b].data());
  }
  std::vector<double> r(static_cast<std::size_t>(residuals)), rp(r.size()), rm(r.size());
  EXPECT_TRUE(cost.Evaluate(params.data(), r.data(), jac_ptr.data()));
  double worst = 0;
  const double h = 1e-6;
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    for (int k = 0; k < sizes[b]; ++k) {
      double& x = (*blocks[b])[static_cast<std::size_t>(k)];
      const double x0 = x;
      x = x0 + h;
      EXPECT_TRUE(cost.Evaluate(params.data(), rp.data(), nullptr));
      x = x0 - h;
      EXPECT_TRUE(cost.Evaluate(params.data(), rm.data(), nullptr));
      x = x0;
      for (int i = 0; i < residuals; ++i) {
        const double numeric = (rp[static_cast<std::size_t>(i)] - rm[static_cast<std::size_t>(i)]) / (2 * h);
        const double analytic = jac[b][static_cast<std::size_t>(i * sizes[b] + k)];
        worst = std::max(worst, std::abs(analytic - numeric) / std::max(1.0, std::abs(numeric)));
      }
    }
  }
  return worst;
}

class ObjectiveDerivatives : public testing::TestWithParam<bool> {
 protected:
  body::BodyModel body_ = GetParam() ? body::BodyModel::load_smpl_npz(ROBUSTCAP_TEST_DATA_DIR "/body/smpl_synth.npz")
                                     : body::BodyModel::default_body();
  detail::BodyTables tables_{body_};
};

TEST_P(ObjectiveDerivatives, FrameTermsMatchCentralDifferences) {
  std::mt19937_64 rng(5);
  for (const bool imu_gradient : {true, false}) {
    for (int trial = 0; trial < 4; ++trial) {
      Params p = random_params(rng);
      const detail::FrameData f = random_frame(rng);
      ceres::AutoDiffCostFunction<detail::FrameCost, detail::kFrameResiduals, kPoseParams, 3> cost(
          new detail::FrameCost{&tables_, &f, camera_K(), RefineWeights{}, 100.0, imu_gradient});
      EXPECT_LT(jacobian_error(cost, {&p.axis_angles, &p.root}), 2e-5) << "trial " << trial << " imu " << imu_gradient;
    }
  }
}

TEST_P(ObjectiveDerivatives, SmoothnessTermsMatchCentralDifferences) {
  std::mt19937_64 rng(6);
  for (int trial = 0; trial < 3; ++trial) {
    Params a = random_params(rng), b = random_params(rng);
    const detail::FrameData f = random_frame(rng);
    const detail::SmoothCost smooth{&tables_, &f, camera_K(), RefineWeights{}, 1.0, 0.001};
    // The frame-by-frame analytic chain rule the solver uses, and plain autodiff over both frames.
    detail::SmoothCostFunction cost(smooth);
    ceres::AutoDiffCostFunction<detail::SmoothCost, detail::kSmoothResiduals, kPoseParams, 3, kPoseParams, 3> autodiff(
        new detail::SmoothCost(smooth));
    EXPECT_LT(jacobian_error(cost, {&a.axis_angles, &a.root, &b.axis_angles, &b.root}), 2e-5) << "trial " << trial;
    EXPECT_LT(jacobian_error(autodiff, {&a.axis_angles, &a.root, &b.axis_angles, &b.root}), 2e-5) << "trial " << trial;
    // Both give the same residuals and Jacobians (to rounding).
    const double* params[] = {a.axis_angles.data(), a.root.data(), b.axis_angles.data(), b.root.data()};
    std::vector<double> r1(detail::kSmoothResiduals), r2(r1.size());
    std::vector<std::vector<double>> j1, j2;
    std::vector<double*> p1, p2;
    for (const int size : {kPoseParams, 3, kPoseParams, 3}) {
      j1.emplace_back(static_cast<std::size_t>(detail::kSmoothResiduals * size));
      j2.emplace_back(static_cast<std::size_t>(detail::kSmoothResiduals * size));
    }
    for (std::size_t k = 0; k < 4; ++k) {
      p1.push_back(j1[k].data());
      p2.push_back(j2[k].data());
    }
    ASSERT_TRUE(cost.Evaluate(params, r1.data(), p1.data()));
    ASSERT_TRUE(autodiff.Evaluate(params, r2.data(), p2.data()));
    for (std::size_t i = 0; i < r1.size(); ++i) EXPECT_NEAR(r1[i], r2[i], 1e-12 * std::max(1.0, std::abs(r2[i])));
    for (std::size_t k = 0; k < 4; ++k)
      for (std::size_t i = 0; i < j1[k].size(); ++i) EXPECT_NEAR(j1[k][i], j2[k][i], 1e-9 * std::max(1.0, std::abs(j2[k][i])));
  }
}

INSTANTIATE_TEST_SUITE_P(Bodies, ObjectiveDerivatives, testing::Values(false, true),
                         [](const auto& info) { return info.param ? std::string("SkinnedMesh") : std::string("BuiltIn"); });

TEST(ObjectiveDerivatives, PosePriorMatchesCentralDifferences) {
  const PosePrior prior = load_pose_prior(ROBUSTCAP_TEST_DATA_DIR "/refine/gmm.npz");
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 4; ++trial) {
    Params p = random_params(rng);
    detail::PriorCost cost(prior, 0.1);
    EXPECT_LT(jacobian_error(cost, {&p.axis_angles}), 1e-6) << "trial " << trial;
  }
}

// The templated kinematics is the body layer's: the same joints and landmarks as
// body::forward_kinematics + landmark_positions.
TEST_P(ObjectiveDerivatives, TemplatedLandmarksEqualTheBodyLayers) {
  std::mt19937_64 rng(9);
  const Params p = random_params(rng);
  std::array<std::array<double, 9>, body::kNumJoints> global;
  std::array<std::array<double, 3>, body::kNumJoints> joints;
  std::array<std::array<double, 3>, body::kNumLandmarks> m;
  detail::pose_body(tables_, p.axis_angles.data(), p.root.data(), global, joints);
  detail::posed_landmarks(tables_, global, joints, m);

  std::array<math::Mat3f, body::kNumJoints> local, g;
  std::array<math::Vec3f, body::kNumJoints> j;
  std::array<math::Vec3f, body::kNumLandmarks> lm;
  for (int i = 0; i < body::kNumJoints; ++i) {
    local[static_cast<std::size_t>(i)] =
        math::axis_angle_to_matrix(math::Vec3d(p.axis_angles[3 * i], p.axis_angles[3 * i + 1], p.axis_angles[3 * i + 2])).cast<float>();
  }
  body::forward_kinematics(body_, local, math::Vec3f(p.root[0], p.root[1], p.root[2]), g, j);
  body::landmark_positions(body_, g, j, lm);
  for (int n = 0; n < body::kNumLandmarks; ++n) {
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(m[static_cast<std::size_t>(n)][k], lm[static_cast<std::size_t>(n)][k], 2e-5) << n;
  }
}

}  // namespace
}  // namespace robustcap::refine
