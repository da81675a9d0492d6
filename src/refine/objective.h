#pragma once
// The refinement objective's pieces (spec §8), templated on the scalar so Ceres differentiates
// them automatically: forward kinematics from axis-angles, the 33 landmark sites (sync_mp3d), the
// pinhole projection, and one cost functor per kind of residual block. Private to the refine
// layer; the tests include it to check the derivatives against finite differences.
//
// A residual r of a block contributes r² to the objective in spec units (weight² × term); Ceres
// minimises ½ Σ r², which has the same minimiser.
#include <array>
#include <cmath>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "robustcap/body/body_model.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/refine/pose_prior.h"
#include "robustcap/refine/refinement.h"

namespace robustcap::refine::detail {

inline constexpr int kNumJoints = body::kNumJoints;
inline constexpr int kNumLandmarks = body::kNumLandmarks;
inline constexpr int kPoseParams = 3 * kNumJoints;  // axis-angle of every joint, root first
inline constexpr int kReprojectionResiduals = 2 * kNumLandmarks;
inline constexpr int kConsistencyResiduals = 3 * (kNumLandmarks - 1);  // landmarks 1-32 relative to the nose
inline constexpr int kImuResiduals = 3 * body::kNumImus;
inline constexpr int kAngleResiduals = 4;
inline constexpr int kFrameResiduals = kReprojectionResiduals + kConsistencyResiduals + kImuResiduals + kAngleResiduals;
inline constexpr int kSmoothResiduals = 2 * kNumLandmarks + 3 * kNumLandmarks;

// Spec §8's angle prior: entries of the 69 non-root components and their signs (elbows' and
// knees' bending axes).
inline constexpr std::array<int, kAngleResiduals> kAnglePriorIndex = {52, 55, 9, 12};
inline constexpr std::array<double, kAngleResiduals> kAnglePriorSign = {1.0, -1.0, -1.0, -1.0};

// The body in double precision, in the form the templated kinematics reads.
struct BodyTables {
  std::array<std::array<double, 3>, kNumJoints> bones{};
  std::array<std::array<double, 3>, kNumJoints> rest_joints{};
  struct LandmarkSite {
    int override_joint = -1;  // sync_mp3d: the landmark is this joint's position
    int joint = 0;            // built-in body: offset from this joint in its frame
    std::array<double, 3> offset{};
    std::array<double, 3> rest_position{};         // mesh body: the rest vertex ...
    std::vector<std::pair<int, double>> weights;   // ... and its skinning weights
  };
  std::array<LandmarkSite, kNumLandmarks> landmarks;
  explicit BodyTables(const body::BodyModel& body);
};

// Everything about one frame the costs compare with (fixed during the fit).
struct FrameData {
  std::array<double, kReprojectionResiduals> keypoints_px{};  // u, v per landmark
  std::array<double, kNumLandmarks> confidence{};             // 0 for the landmarks left out
  std::array<double, 3 * kNumLandmarks> target_relative{};    // M⁰_n − M⁰_0 of the online estimate (n = 0 unused)
  std::array<double, 9 * body::kNumImus> imu_R{};             // camera_R_bone, row-major
  bool any_landmark = false;
};

// Global rotations (row-major 3x3 each) and joint positions (camera frame) from 72 axis-angles and
// the root position, then the 33 landmarks.
template <typename T>
void pose_body(const BodyTables& body, const T* axis_angles, const T* root_position,
               std::array<std::array<T, 9>, kNumJoints>& global, std::array<std::array<T, 3>, kNumJoints>& joints) {
  std::array<T, 9> local;
  for (int i = 0; i < kNumJoints; ++i) {
    ceres::AngleAxisToRotationMatrix(axis_angles + 3 * i, ceres::RowMajorAdapter3x3(local.data()));
    if (i == 0) {
      global[0] = local;
      for (int k = 0; k < 3; ++k) joints[0][k] = root_position[k] + T(body.bones[0][k]);
      continue;
    }
    const int p = body::kParents[static_cast<std::size_t>(i)];
    const auto& G = global[static_cast<std::size_t>(p)];
    auto& out = global[static_cast<std::size_t>(i)];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) out[3 * r + c] = G[3 * r] * local[c] + G[3 * r + 1] * local[3 + c] + G[3 * r + 2] * local[6 + c];
    }
    const auto& b = body.bones[static_cast<std::size_t>(i)];
    for (int r = 0; r < 3; ++r) {
      joints[static_cast<std::size_t>(i)][r] = joints[static_cast<std::size_t>(p)][r] + G[3 * r] * b[0] + G[3 * r + 1] * b[1] + G[3 * r + 2] * b[2];
    }
  }
}

template <typename T>
void posed_landmarks(const BodyTables& body, const std::array<std::array<T, 9>, kNumJoints>& global,
                     const std::array<std::array<T, 3>, kNumJoints>& joints, std::array<std::array<T, 3>, kNumLandmarks>& out) {
  for (int n = 0; n < kNumLandmarks; ++n) {
    const auto& site = body.landmarks[static_cast<std::size_t>(n)];
    auto& m = out[static_cast<std::size_t>(n)];
    if (site.override_joint >= 0) {
      m = joints[static_cast<std::size_t>(site.override_joint)];
    } else if (site.weights.empty()) {
      const auto& G = global[static_cast<std::size_t>(site.joint)];
      const auto& p = joints[static_cast<std::size_t>(site.joint)];
      for (int r = 0; r < 3; ++r) m[r] = p[r] + G[3 * r] * site.offset[0] + G[3 * r + 1] * site.offset[1] + G[3 * r + 2] * site.offset[2];
    } else {
      // Linear blend skinning of the vertex: Σ w (G_j (v − J~_j) + p_j − t) + t.
      const auto& t = joints[0];
      for (int r = 0; r < 3; ++r) m[r] = T(0);
      for (const auto& [j, w] : site.weights) {
        const auto& G = global[static_cast<std::size_t>(j)];
        const auto& p = joints[static_cast<std::size_t>(j)];
        const auto& rj = body.rest_joints[static_cast<std::size_t>(j)];
        const double d0 = site.rest_position[0] - rj[0], d1 = site.rest_position[1] - rj[1], d2 = site.rest_position[2] - rj[2];
        for (int r = 0; r < 3; ++r) m[r] += w * (G[3 * r] * d0 + G[3 * r + 1] * d1 + G[3 * r + 2] * d2 + p[r] - t[r]);
      }
      for (int r = 0; r < 3; ++r) m[r] += t[r];
    }
  }
}

// π(M) = K (X/Z, Y/Z, 1), pixels. False when the point is not in front of the camera.
template <typename T>
bool project(const math::Mat3d& K, const std::array<T, 3>& m, T& u, T& v) {
  if (!(m[2] > T(1e-3))) return false;
  const T x = m[0] / m[2], y = m[1] / m[2];
  u = K(0, 0) * x + K(0, 1) * y + K(0, 2);
  v = K(1, 1) * y + K(1, 2);
  return true;
}

// √ of the Geman-McClure ρ(e) = σ² e² / (σ² + e²), signed like e.
template <typename T>
T robust_residual(const T& e, double sigma) {
  return sigma * e / ceres::sqrt(T(sigma * sigma) + e * e);
}

// A signed residual whose square is e² / √(e² + ε²): |e| away from 0, smooth at 0.
template <typename T>
T l1_residual(const T& e, double epsilon) {
  return e / ceres::sqrt(ceres::sqrt(e * e + T(epsilon * epsilon)));
}

// Axis-angle of a⁻¹ b for row-major rotations (a given as doubles).
template <typename T>
void relative_axis_angle(const double* a_row_major, const std::array<T, 9>& b, T* axis_angle) {
  std::array<T, 9> rel;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      rel[3 * r + c] = a_row_major[r] * b[c] + a_row_major[3 + r] * b[3 + c] + a_row_major[6 + r] * b[6 + c];
    }
  }
  ceres::RotationMatrixToAngleAxis(ceres::RowMajorAdapter3x3(static_cast<const T*>(rel.data())), axis_angle);
}

// One frame's reprojection, 3D consistency, IMU and angle-prior residuals (parameters: 72
// axis-angles, 3 root position).
struct FrameCost {
  const BodyTables* body;
  const FrameData* frame;
  math::Mat3d K;
  RefineWeights weights;
  double sigma_px;
  bool imu_with_gradient;

  template <typename T>
  bool operator()(const T* axis_angles, const T* root_position, T* residuals) const {
    std::array<std::array<T, 9>, kNumJoints> global;
    std::array<std::array<T, 3>, kNumJoints> joints;
    std::array<std::array<T, 3>, kNumLandmarks> m;
    pose_body(*body, axis_angles, root_position, global, joints);
    posed_landmarks(*body, global, joints, m);
    T* r = residuals;
    for (int n = 0; n < kNumLandmarks; ++n) {
      const double c = frame->confidence[static_cast<std::size_t>(n)];
      T u, v;
      if (c == 0.0) {
        r[0] = r[1] = T(0);
      } else {
        if (!project(K, m[static_cast<std::size_t>(n)], u, v)) return false;
        r[0] = weights.reprojection * c * robust_residual(u - frame->keypoints_px[2 * n], sigma_px);
        r[1] = weights.reprojection * c * robust_residual(v - frame->keypoints_px[2 * n + 1], sigma_px);
      }
      r += 2;
    }
    for (int n = 1; n < kNumLandmarks; ++n) {
      for (int k = 0; k < 3; ++k) {
        *r++ = weights.consistency_3d *
               ((m[static_cast<std::size_t>(n)][k] - m[0][k]) - frame->target_relative[3 * static_cast<std::size_t>(n) + k]);
      }
    }
    for (int i = 0; i < body::kNumImus; ++i) {
      if (imu_with_gradient) {
        relative_axis_angle(frame->imu_R.data() + 9 * i, global[static_cast<std::size_t>(body::kImuJoint[static_cast<std::size_t>(i)])], r);
        for (int k = 0; k < 3; ++k) r[k] *= weights.imu;
      } else {
        r[0] = r[1] = r[2] = T(0);  // the original's term is a constant; evaluate_terms reports it
      }
      r += 3;
    }
    for (int k = 0; k < kAngleResiduals; ++k) {
      *r++ = weights.angle_prior * ceres::exp(kAnglePriorSign[static_cast<std::size_t>(k)] * axis_angles[3 + kAnglePriorIndex[static_cast<std::size_t>(k)]]);
    }
    return true;
  }
};

// The pose prior's quadratic part, ‖(w/√2) U_m (θ − μ_m)‖², for the component nearest θ (chosen at
// every evaluation, as the merged form's min does); parameter: the 72 axis-angles.
class PriorCost final : public ceres::SizedCostFunction<kPriorDims, kPoseParams> {
 public:
  PriorCost(const PosePrior& prior, double weight) : prior_(prior), scale_(weight / std::sqrt(2.0)) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  const PosePrior& prior_;
  double scale_;
};

// 2D and 3D smoothness between frame t − 1 and t (parameters: t − 1's axis-angles and root, then t's).
struct SmoothCost {
  const BodyTables* body;
  const FrameData* frame;  // frame t: its confidences weight both terms
  math::Mat3d K;
  RefineWeights weights;
  double epsilon_px, epsilon_m;

  template <typename T>
  bool operator()(const T* aa_prev, const T* root_prev, const T* aa, const T* root, T* residuals) const {
    std::array<std::array<T, 9>, kNumJoints> global;
    std::array<std::array<T, 3>, kNumJoints> joints;
    std::array<std::array<T, 3>, kNumLandmarks> m_prev, m;
    pose_body(*body, aa_prev, root_prev, global, joints);
    posed_landmarks(*body, global, joints, m_prev);
    pose_body(*body, aa, root, global, joints);
    posed_landmarks(*body, global, joints, m);
    T* r = residuals;
    for (int n = 0; n < kNumLandmarks; ++n) {
      const double c = frame->confidence[static_cast<std::size_t>(n)];
      const auto& a = m_prev[static_cast<std::size_t>(n)];
      const auto& b = m[static_cast<std::size_t>(n)];
      if (c == 0.0) {
        for (int k = 0; k < 5; ++k) r[k] = T(0);
        r += 5;
        continue;
      }
      T ua, va, ub, vb;
      if (!project(K, a, ua, va) || !project(K, b, ub, vb)) return false;
      r[0] = weights.smooth_2d * c * l1_residual(ub - ua, epsilon_px);
      r[1] = weights.smooth_2d * c * l1_residual(vb - va, epsilon_px);
      for (int k = 0; k < 3; ++k) r[2 + k] = weights.smooth_3d * c * l1_residual(b[k] - a[k], epsilon_m);
      r += 5;
    }
    return true;
  }
};

// SmoothCost with its derivatives taken frame by frame: each residual is a function of the
// difference f(θ_t) − f(θ_{t−1}) of one landmark coordinate, so the chain rule needs each frame's
// landmarks differentiated by that frame's 75 parameters only (two Jet<75> passes instead of one
// Jet<150> pass over both frames). Same values as AutoDiffCostFunction<SmoothCost> (a test).
class SmoothCostFunction final : public ceres::SizedCostFunction<kSmoothResiduals, kPoseParams, 3, kPoseParams, 3> {
 public:
  explicit SmoothCostFunction(SmoothCost cost) : cost_(cost) {}

  bool Evaluate(const double* const* parameters, double* residuals, double** jacobians) const override {
    if (jacobians == nullptr) return cost_(parameters[0], parameters[1], parameters[2], parameters[3], residuals);
    using J = ceres::Jet<double, kPoseParams + 3>;
    // Per frame: (u, v, x, y, z) of every landmark with its derivatives by the frame's parameters.
    std::array<std::array<J, 5>, kNumLandmarks> f[2];
    for (int side = 0; side < 2; ++side) {
      std::array<J, kPoseParams> aa;
      std::array<J, 3> root;
      for (int k = 0; k < kPoseParams; ++k) aa[static_cast<std::size_t>(k)] = J(parameters[2 * side][k], k);
      for (int k = 0; k < 3; ++k) root[static_cast<std::size_t>(k)] = J(parameters[2 * side + 1][k], kPoseParams + k);
      std::array<std::array<J, 9>, kNumJoints> global;
      std::array<std::array<J, 3>, kNumJoints> joints;
      std::array<std::array<J, 3>, kNumLandmarks> m;
      pose_body(*cost_.body, aa.data(), root.data(), global, joints);
      posed_landmarks(*cost_.body, global, joints, m);
      for (int n = 0; n < kNumLandmarks; ++n) {
        auto& out = f[side][static_cast<std::size_t>(n)];
        if (cost_.frame->confidence[static_cast<std::size_t>(n)] == 0.0) continue;
        if (!project(cost_.K, m[static_cast<std::size_t>(n)], out[0], out[1])) return false;
        for (int k = 0; k < 3; ++k) out[2 + static_cast<std::size_t>(k)] = m[static_cast<std::size_t>(n)][static_cast<std::size_t>(k)];
      }
    }
    for (int b = 0; b < 4; ++b) {
      if (jacobians[b] != nullptr) std::fill_n(jacobians[b], kSmoothResiduals * (b % 2 == 0 ? kPoseParams : 3), 0.0);
    }
    for (int n = 0; n < kNumLandmarks; ++n) {
      const double c = cost_.frame->confidence[static_cast<std::size_t>(n)];
      for (int k = 0; k < 5; ++k) {
        const int row = 5 * n + k;
        if (c == 0.0) {
          residuals[row] = 0.0;
          continue;
        }
        const J& a = f[0][static_cast<std::size_t>(n)][static_cast<std::size_t>(k)];
        const J& b = f[1][static_cast<std::size_t>(n)][static_cast<std::size_t>(k)];
        const double weight = (k < 2 ? cost_.weights.smooth_2d : cost_.weights.smooth_3d) * c;
        const ceres::Jet<double, 1> e(b.a - a.a, 0);
        const ceres::Jet<double, 1> r = weight * l1_residual(e, k < 2 ? cost_.epsilon_px : cost_.epsilon_m);
        residuals[row] = r.a;
        const double slope = r.v[0];
        for (int side = 0; side < 2; ++side) {
          const J& g = side == 0 ? a : b;
          const double sign = side == 0 ? -slope : slope;
          if (double* jac = jacobians[2 * side]) {
            for (int q = 0; q < kPoseParams; ++q) jac[row * kPoseParams + q] = sign * g.v[q];
          }
          if (double* jac = jacobians[2 * side + 1]) {
            for (int q = 0; q < 3; ++q) jac[row * 3 + q] = sign * g.v[kPoseParams + q];
          }
        }
      }
    }
    return true;
  }

 private:
  SmoothCost cost_;
};

}  // namespace robustcap::refine::detail
