// Point-set, rotation and trajectory metric primitives (spec §2, §9.2; TransPose/PIP metrics).
#include "robustcap/eval/metrics.h"

#include <Eigen/SVD>
#include <cassert>
#include <cmath>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::eval {

void MetricsOptions::validate() const {
  if (!std::isfinite(fps) || fps <= 0) {
    throw Error(ErrorKind::kValue, "metrics options: fps is " + std::to_string(fps) + ", expected > 0");
  }
}


Similarity procrustes(std::span<const Vec3f> predicted, std::span<const Vec3f> truth) {
  assert(predicted.size() == truth.size() && !predicted.empty());
  const double n = static_cast<double>(predicted.size());
  Vec3d mu_x = Vec3d::Zero();
  Vec3d mu_y = Vec3d::Zero();
  for (std::size_t i = 0; i < predicted.size(); ++i) {
    mu_x += predicted[i].cast<double>();
    mu_y += truth[i].cast<double>();
  }
  mu_x /= n;
  mu_y /= n;
  // K = Xc * Yc^T with points as columns, accumulated point by point.
  Eigen::Matrix3d K = Eigen::Matrix3d::Zero();
  double norm_x = 0;
  for (std::size_t i = 0; i < predicted.size(); ++i) {
    const Vec3d xc = predicted[i].cast<double>() - mu_x;
    const Vec3d yc = truth[i].cast<double>() - mu_y;
    K += xc * yc.transpose();
    norm_x += xc.squaredNorm();
  }
  Similarity out;
  if (norm_x == 0) {
    // All predicted points coincide: no rotation is determined and the best scale is 0.
    out.scale = 0;
    out.rotation = Mat3d::Identity();
    out.translation = mu_y;
    return out;
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(K, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d V = svd.matrixV();
  // Z = diag(1, 1, sign(det(U V^T))) keeps R a proper rotation (no reflection).
  Eigen::Matrix3d Z = Eigen::Matrix3d::Identity();
  Z(2, 2) = (U * V.transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R = V * Z * U.transpose();
  out.rotation = R;
  out.scale = (R * K).trace() / norm_x;
  out.translation = mu_y - out.scale * (R * mu_x);
  return out;
}

double mean_distance_m(std::span<const Vec3f> a, std::span<const Vec3f> b) {
  assert(a.size() == b.size() && !a.empty());
  double sum = 0;
  for (std::size_t i = 0; i < a.size(); ++i) sum += (a[i].cast<double>() - b[i].cast<double>()).norm();
  return sum / static_cast<double>(a.size());
}

double procrustes_mean_distance_m(std::span<const Vec3f> predicted, std::span<const Vec3f> truth) {
  const Similarity s = procrustes(predicted, truth);
  double sum = 0;
  for (std::size_t i = 0; i < predicted.size(); ++i) {
    sum += (s.apply(predicted[i].cast<double>()) - truth[i].cast<double>()).norm();
  }
  return sum / static_cast<double>(predicted.size());
}

double angle_between_rad(const Mat3f& a, const Mat3f& b) {
  const Mat3d d = a.cast<double>().transpose() * b.cast<double>();
  // For a rotation by theta: trace = 1 + 2 cos(theta), |vee(D - D^T)| = 2 sin(theta).
  const double cos_part = d.trace() - 1.0;
  const Vec3d vee(d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1));
  return std::atan2(vee.norm(), cos_part);
}

std::vector<double> jitter_per_frame_m_s3(std::span<const Vec3f> positions, int num_points, double fps) {
  assert(num_points > 0);
  const int frames = static_cast<int>(positions.size()) / num_points;
  std::vector<double> out;
  if (frames < 4) return out;
  out.resize(static_cast<std::size_t>(frames - 3));
  const double fps3 = fps * fps * fps;
  for (int k = 0; k + 3 < frames; ++k) {
    double sum = 0;
    for (int j = 0; j < num_points; ++j) {
      auto p = [&](int f) { return positions[static_cast<std::size_t>(f * num_points + j)].cast<double>(); };
      // p[k+3] - 3 p[k+2] + 3 p[k+1] - p[k]: PIP's third difference.
      sum += ((p(k + 3) - 3.0 * p(k + 2) + 3.0 * p(k + 1) - p(k)) * fps3).norm();
    }
    out[static_cast<std::size_t>(k)] = sum / num_points;
  }
  return out;
}

std::string_view to_string(TranslationAlignment alignment) noexcept {
  switch (alignment) {
    case TranslationAlignment::kNone: return "none";
    case TranslationAlignment::kFirstFrame: return "first";
    case TranslationAlignment::kLastFrame: return "last";
  }
  return "?";
}

std::vector<double> translation_errors_m(std::span<const Vec3f> predicted, std::span<const Vec3f> truth,
                                         TranslationAlignment alignment) {
  assert(predicted.size() == truth.size() && !predicted.empty());
  Vec3d shift = Vec3d::Zero();
  if (alignment == TranslationAlignment::kFirstFrame) {
    shift = truth.front().cast<double>() - predicted.front().cast<double>();
  } else if (alignment == TranslationAlignment::kLastFrame) {
    shift = truth.back().cast<double>() - predicted.back().cast<double>();
  }
  std::vector<double> out(predicted.size());
  for (std::size_t i = 0; i < predicted.size(); ++i) {
    out[i] = (predicted[i].cast<double>() + shift - truth[i].cast<double>()).norm();
  }
  return out;
}

std::string_view to_string(KeypointSet set) noexcept {
  switch (set) {
    case KeypointSet::kSmplJoints24: return "smpl24";
    case KeypointSet::kH36m14: return "h36m14";
  }
  return "?";
}

}  // namespace robustcap::eval
