// Rotation conversions (spec §0, §2). Every template is instantiated for float and double at the end.
#include "robustcap/math/rotation.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cassert>
#include <cctype>
#include <cmath>
#include <limits>
#include <numbers>

namespace robustcap::math {

namespace {

// Below this squared angle the Rodrigues / quaternion coefficients switch to their Taylor series:
// sin(t)/t and (1-cos t)/t^2 lose all precision to cancellation long before t reaches 0.
template <typename S> constexpr S small_angle_sq() {
  return std::is_same_v<S, float> ? S(1e-6) : S(1e-12);
}

template <typename S> Vec4<S> normalized_quaternion(const Vec4<S>& q) {
  const S n = q.norm();
  return n > S(0) ? Vec4<S>(q / n) : Vec4<S>(S(1), S(0), S(0), S(0));
}

// The three axes (0 = X, 1 = Y, 2 = Z) of each order, in channel order.
constexpr int kEulerAxes[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

template <typename S> Mat3<S> axis_rotation(int axis, S angle_rad) {
  switch (axis) {
    case 0: return rotation_x(angle_rad);
    case 1: return rotation_y(angle_rad);
    default: return rotation_z(angle_rad);
  }
}

}  // namespace

template <typename S> Mat3<S> skew(const Vec3<S>& k) {
  Mat3<S> m;
  m << S(0), -k.z(), k.y(),  //
      k.z(), S(0), -k.x(),   //
      -k.y(), k.x(), S(0);
  return m;
}

template <typename S> Mat3<S> axis_angle_to_matrix(const Vec3<S>& axis_angle) {
  const S theta_sq = axis_angle.squaredNorm();
  const Mat3<S> K = skew(axis_angle);  // = theta [k]x
  S sin_over_theta;
  S one_minus_cos_over_theta_sq;
  if (theta_sq < small_angle_sq<S>()) {
    sin_over_theta = S(1) - theta_sq / S(6);
    one_minus_cos_over_theta_sq = S(0.5) - theta_sq / S(24);
  } else {
    const S theta = std::sqrt(theta_sq);
    sin_over_theta = std::sin(theta) / theta;
    // 1 - cos t = 2 sin^2(t/2) without the cancellation of the direct form.
    const S half_sin = std::sin(theta / S(2));
    one_minus_cos_over_theta_sq = S(2) * half_sin * half_sin / theta_sq;
  }
  // cos(t) I + (1 - cos t) k k^T = I + (1 - cos t) [k]x^2, which keeps the identity exact at t = 0.
  return Mat3<S>::Identity() + sin_over_theta * K + one_minus_cos_over_theta_sq * (K * K);
}

template <typename S> Vec3<S> matrix_to_axis_angle(const Mat3<S>& R) {
  // Through the quaternion: Shepperd's method picks the best-conditioned component, so the axis
  // stays accurate near pi, and atan2 keeps the angle accurate near 0.
  return quaternion_to_axis_angle(matrix_to_quaternion(R));
}

template <typename S> Mat3<S> quaternion_to_matrix(const Vec4<S>& wxyz) {
  const Vec4<S> q = normalized_quaternion(wxyz);
  const S w = q[0], x = q[1], y = q[2], z = q[3];
  Mat3<S> R;
  R << S(1) - S(2) * (y * y + z * z), S(2) * (x * y - w * z), S(2) * (w * y + x * z),  //
      S(2) * (x * y + w * z), S(1) - S(2) * (x * x + z * z), S(2) * (y * z - w * x),   //
      S(2) * (x * z - w * y), S(2) * (w * x + y * z), S(1) - S(2) * (x * x + y * y);
  return R;
}

template <typename S> Vec4<S> matrix_to_quaternion(const Mat3<S>& R) {
  const S trace = R(0, 0) + R(1, 1) + R(2, 2);
  Vec4<S> q;
  if (trace >= R(0, 0) && trace >= R(1, 1) && trace >= R(2, 2)) {
    const S r = std::sqrt(std::max(S(0), S(1) + trace));
    const S s = S(0.5) / r;
    q << S(0.5) * r, (R(2, 1) - R(1, 2)) * s, (R(0, 2) - R(2, 0)) * s, (R(1, 0) - R(0, 1)) * s;
  } else if (R(0, 0) >= R(1, 1) && R(0, 0) >= R(2, 2)) {
    const S r = std::sqrt(std::max(S(0), S(1) + R(0, 0) - R(1, 1) - R(2, 2)));
    const S s = S(0.5) / r;
    q << (R(2, 1) - R(1, 2)) * s, S(0.5) * r, (R(0, 1) + R(1, 0)) * s, (R(0, 2) + R(2, 0)) * s;
  } else if (R(1, 1) >= R(2, 2)) {
    const S r = std::sqrt(std::max(S(0), S(1) - R(0, 0) + R(1, 1) - R(2, 2)));
    const S s = S(0.5) / r;
    q << (R(0, 2) - R(2, 0)) * s, (R(0, 1) + R(1, 0)) * s, S(0.5) * r, (R(1, 2) + R(2, 1)) * s;
  } else {
    const S r = std::sqrt(std::max(S(0), S(1) - R(0, 0) - R(1, 1) + R(2, 2)));
    const S s = S(0.5) / r;
    q << (R(1, 0) - R(0, 1)) * s, (R(0, 2) + R(2, 0)) * s, (R(1, 2) + R(2, 1)) * s, S(0.5) * r;
  }
  if (q[0] < S(0)) q = -q;
  return normalized_quaternion(q);
}

template <typename S> Vec4<S> axis_angle_to_quaternion(const Vec3<S>& axis_angle) {
  const S theta_sq = axis_angle.squaredNorm();
  S half_sin_over_theta;  // sin(t/2) / t
  S half_cos;
  if (theta_sq < small_angle_sq<S>()) {
    half_sin_over_theta = S(0.5) - theta_sq / S(48);
    half_cos = S(1) - theta_sq / S(8);
  } else {
    const S theta = std::sqrt(theta_sq);
    half_sin_over_theta = std::sin(theta / S(2)) / theta;
    half_cos = std::cos(theta / S(2));
  }
  Vec4<S> q;
  q << half_cos, axis_angle * half_sin_over_theta;
  return q;
}

template <typename S> Vec3<S> quaternion_to_axis_angle(const Vec4<S>& wxyz) {
  Vec4<S> q = normalized_quaternion(wxyz);
  if (q[0] < S(0)) q = -q;  // the same rotation with angle in [0, pi]
  const Vec3<S> v = q.template tail<3>();
  const S v_norm_sq = v.squaredNorm();
  S angle_over_v_norm;  // theta / |v|, theta = 2 atan2(|v|, w)
  if (v_norm_sq < small_angle_sq<S>()) {
    // theta/|v| = 2/w (1 - |v|^2 / (3 w^2) + ...) for small |v|; w is then close to 1.
    angle_over_v_norm = S(2) / q[0] * (S(1) - v_norm_sq / (S(3) * q[0] * q[0]));
  } else {
    const S v_norm = std::sqrt(v_norm_sq);
    angle_over_v_norm = S(2) * std::atan2(v_norm, q[0]) / v_norm;
  }
  return v * angle_over_v_norm;
}

template <typename S> Vec4<S> quaternion_multiply(const Vec4<S>& a, const Vec4<S>& b) {
  Vec4<S> q;
  q << a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
      a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
      a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
      a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
  return q;
}

template <typename S> Mat3<S> r6d_to_matrix(const Vec6<S>& r6d) {
  // Exactly the original's arithmetic: a zero or degenerate input divides by zero and the NaNs
  // produced are replaced by 0 afterwards (not a fallback rotation).
  const Vec3<S> a = r6d.template head<3>();
  const Vec3<S> b = r6d.template tail<3>();
  const Vec3<S> c0 = a / a.norm();
  const Vec3<S> b_perp = b - c0.dot(b) * c0;
  const Vec3<S> c1 = b_perp / b_perp.norm();
  const Vec3<S> c2 = c0.cross(c1);
  Mat3<S> R;
  R.col(0) = c0;
  R.col(1) = c1;
  R.col(2) = c2;
  for (int i = 0; i < 9; ++i) {
    if (std::isnan(R.data()[i])) R.data()[i] = S(0);
  }
  return R;
}

template <typename S> Vec6<S> matrix_to_r6d(const Mat3<S>& R) {
  Vec6<S> r;
  r << R(0, 0), R(1, 0), R(2, 0), R(0, 1), R(1, 1), R(2, 1);
  return r;
}

std::string_view to_string(EulerOrder order) noexcept {
  switch (order) {
    case EulerOrder::kXYZ: return "XYZ";
    case EulerOrder::kXZY: return "XZY";
    case EulerOrder::kYXZ: return "YXZ";
    case EulerOrder::kYZX: return "YZX";
    case EulerOrder::kZXY: return "ZXY";
    case EulerOrder::kZYX: return "ZYX";
  }
  return "?";
}

bool parse_euler_order(std::string_view text, EulerOrder& order) noexcept {
  if (text.size() != 3) return false;
  char upper[3];
  for (int i = 0; i < 3; ++i) upper[i] = static_cast<char>(std::toupper(static_cast<unsigned char>(text[i])));
  const std::string_view key(upper, 3);
  for (int i = 0; i < 6; ++i) {
    const auto candidate = static_cast<EulerOrder>(i);
    if (to_string(candidate) == key) {
      order = candidate;
      return true;
    }
  }
  return false;
}

int euler_axis(EulerOrder order, int i) noexcept { return kEulerAxes[static_cast<int>(order)][i]; }

template <typename S> Mat3<S> euler_to_matrix(const Vec3<S>& angles_rad, EulerOrder order) {
  return axis_rotation(euler_axis(order, 0), angles_rad[0]) * axis_rotation(euler_axis(order, 1), angles_rad[1]) *
         axis_rotation(euler_axis(order, 2), angles_rad[2]);
}

template <typename S> Vec3<S> matrix_to_euler(const Mat3<S>& R, EulerOrder order) {
  // R = R_i(a) R_j(b) R_k(c) with (i, j, k) a permutation of the axes; `sign` is +1 for the cyclic
  // permutations (XYZ, YZX, ZXY) and -1 for the others. Then R(i,k) = sign sin(b),
  // R(i,j) = -sign cos(b) sin(c), R(i,i) = cos(b) cos(c), R(j,k) = -sign sin(a) cos(b),
  // R(k,k) = cos(a) cos(b).
  const int i = euler_axis(order, 0), j = euler_axis(order, 1), k = euler_axis(order, 2);
  const S sign = ((j - i + 3) % 3 == 1) ? S(1) : S(-1);
  const S cos_b = std::hypot(R(i, i), R(i, j));
  const S b = std::atan2(sign * R(i, k), cos_b);
  S a, c;
  if (cos_b > S(16) * std::numeric_limits<S>::epsilon()) {
    a = std::atan2(-sign * R(j, k), R(k, k));
    c = std::atan2(-sign * R(i, j), R(i, i));
  } else {
    // Gimbal lock: axes i and k coincide; with c = 0, R = R_i(a) R_j(b) gives R(k,j) = sign sin(a)
    // and R(j,j) = cos(a).
    a = std::atan2(sign * R(k, j), R(j, j));
    c = S(0);
  }
  return Vec3<S>(a, b, c);
}

template <typename S> Mat3<S> rotation_x(S angle_rad) {
  const S c = std::cos(angle_rad), s = std::sin(angle_rad);
  Mat3<S> R;
  R << S(1), S(0), S(0), S(0), c, -s, S(0), s, c;
  return R;
}

template <typename S> Mat3<S> rotation_y(S angle_rad) {
  const S c = std::cos(angle_rad), s = std::sin(angle_rad);
  Mat3<S> R;
  R << c, S(0), s, S(0), S(1), S(0), -s, S(0), c;
  return R;
}

template <typename S> Mat3<S> rotation_z(S angle_rad) {
  const S c = std::cos(angle_rad), s = std::sin(angle_rad);
  Mat3<S> R;
  R << c, -s, S(0), s, c, S(0), S(0), S(0), S(1);
  return R;
}

template <typename S>
Mat3<S> random_rotation(AngleRangeDeg yaw, AngleRangeDeg pitch, AngleRangeDeg roll, std::mt19937_64& rng) {
  constexpr double kDegToRad = std::numbers::pi / 180.0;
  auto draw = [&rng](AngleRangeDeg range) {
    // A reversed range is treated as the same interval rather than undefined behaviour.
    const double lo = std::min(range.lo, range.hi), hi = std::max(range.lo, range.hi);
    return std::uniform_real_distribution<double>(lo, hi)(rng) * kDegToRad;
  };
  // Draw order yaw, pitch, roll is part of the contract: the same seed gives the same rotation.
  const double y = draw(yaw);
  const double p = draw(pitch);
  const double r = draw(roll);
  return (rotation_y<double>(y) * rotation_x<double>(p) * rotation_z<double>(r)).template cast<S>();
}

template <typename S> Vec4<S> slerp(const Vec4<S>& q0, const Vec4<S>& q1, S t) {
  const Vec4<S> a = normalized_quaternion(q0);
  Vec4<S> b = normalized_quaternion(q1);
  S cos_omega = a.dot(b);
  if (cos_omega < S(0)) {  // shortest arc: q and -q are the same rotation
    b = -b;
    cos_omega = -cos_omega;
  }
  if (cos_omega > S(1) - S(64) * std::numeric_limits<S>::epsilon()) {
    // Nearly identical: sin(omega) underflows; the normalised lerp is exact to rounding here.
    return normalized_quaternion(Vec4<S>(lerp(a, b, t)));
  }
  const S omega = std::acos(std::min(cos_omega, S(1)));
  const S sin_omega = std::sin(omega);
  const S w0 = std::sin((S(1) - t) * omega) / sin_omega;
  const S w1 = std::sin(t * omega) / sin_omega;
  return w0 * a + w1 * b;
}

template <typename S> Vec4<S> quaternion_mean(std::span<const Vec4<S>> quaternions) {
  if (quaternions.empty()) return Vec4<S>(S(1), S(0), S(0), S(0));
  Vec4<S> mean_abs = Vec4<S>::Zero();
  for (const auto& q : quaternions) mean_abs += q.cwiseAbs();
  int j_star = 0;
  mean_abs.maxCoeff(&j_star);
  Vec4<S> sum = Vec4<S>::Zero();
  for (const auto& q : quaternions) {
    // sign(0) = 0 as in the original (torch.sign): such a quaternion drops out of the average.
    const S s = q[j_star] > S(0) ? S(1) : (q[j_star] < S(0) ? S(-1) : S(0));
    sum += s * q;
  }
  return normalized_quaternion(sum);
}

template <typename S> S rotation_angle_between(const Mat3<S>& a, const Mat3<S>& b) {
  const Mat3<S> relative = a.transpose() * b;
  return matrix_to_axis_angle(relative).norm();
}

template <typename S> Mat3<S> orthonormalize(const Mat3<S>& M) {
  const Eigen::Matrix<S, 3, 3> m = M;
  Eigen::JacobiSVD<Eigen::Matrix<S, 3, 3>> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix<S, 3, 3> U = svd.matrixU();
  const Eigen::Matrix<S, 3, 3> V = svd.matrixV();
  Eigen::Matrix<S, 3, 3> D = Eigen::Matrix<S, 3, 3>::Identity();
  D(2, 2) = (U * V.transpose()).determinant() < S(0) ? S(-1) : S(1);
  return Mat3<S>(U * D * V.transpose());
}

template <typename S> bool is_rotation(const Mat3<S>& R, S tol) {
  if (!R.allFinite()) return false;
  const S orthogonality = (R.transpose() * R - Mat3<S>::Identity()).cwiseAbs().maxCoeff();
  return orthogonality <= tol && std::abs(R.determinant() - S(1)) <= tol;
}

template <typename S> void axis_angle_to_matrix(std::span<const Vec3<S>> in, std::span<Mat3<S>> out) {
  assert(in.size() == out.size());
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = axis_angle_to_matrix(in[i]);
}
template <typename S> void matrix_to_axis_angle(std::span<const Mat3<S>> in, std::span<Vec3<S>> out) {
  assert(in.size() == out.size());
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = matrix_to_axis_angle(in[i]);
}
template <typename S> void r6d_to_matrix(std::span<const Vec6<S>> in, std::span<Mat3<S>> out) {
  assert(in.size() == out.size());
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = r6d_to_matrix(in[i]);
}
template <typename S> void matrix_to_r6d(std::span<const Mat3<S>> in, std::span<Vec6<S>> out) {
  assert(in.size() == out.size());
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = matrix_to_r6d(in[i]);
}
template <typename S> void quaternion_to_matrix(std::span<const Vec4<S>> in, std::span<Mat3<S>> out) {
  assert(in.size() == out.size());
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = quaternion_to_matrix(in[i]);
}
template <typename S> void matrix_to_quaternion(std::span<const Mat3<S>> in, std::span<Vec4<S>> out) {
  assert(in.size() == out.size());
  for (std::size_t i = 0; i < in.size(); ++i) out[i] = matrix_to_quaternion(in[i]);
}

#define ROBUSTCAP_INSTANTIATE_ROTATION(S)                                                               \
  template Mat3<S> skew<S>(const Vec3<S>&);                                                             \
  template Mat3<S> axis_angle_to_matrix<S>(const Vec3<S>&);                                             \
  template Vec3<S> matrix_to_axis_angle<S>(const Mat3<S>&);                                             \
  template Mat3<S> quaternion_to_matrix<S>(const Vec4<S>&);                                             \
  template Vec4<S> matrix_to_quaternion<S>(const Mat3<S>&);                                             \
  template Vec4<S> axis_angle_to_quaternion<S>(const Vec3<S>&);                                         \
  template Vec3<S> quaternion_to_axis_angle<S>(const Vec4<S>&);                                         \
  template Vec4<S> quaternion_multiply<S>(const Vec4<S>&, const Vec4<S>&);                              \
  template Mat3<S> r6d_to_matrix<S>(const Vec6<S>&);                                                    \
  template Vec6<S> matrix_to_r6d<S>(const Mat3<S>&);                                                    \
  template Mat3<S> euler_to_matrix<S>(const Vec3<S>&, EulerOrder);                                      \
  template Vec3<S> matrix_to_euler<S>(const Mat3<S>&, EulerOrder);                                      \
  template Mat3<S> rotation_x<S>(S);                                                                    \
  template Mat3<S> rotation_y<S>(S);                                                                    \
  template Mat3<S> rotation_z<S>(S);                                                                    \
  template Mat3<S> random_rotation<S>(AngleRangeDeg, AngleRangeDeg, AngleRangeDeg, std::mt19937_64&);   \
  template Vec4<S> slerp<S>(const Vec4<S>&, const Vec4<S>&, S);                                         \
  template Vec4<S> quaternion_mean<S>(std::span<const Vec4<S>>);                                        \
  template S rotation_angle_between<S>(const Mat3<S>&, const Mat3<S>&);                                 \
  template Mat3<S> orthonormalize<S>(const Mat3<S>&);                                                   \
  template bool is_rotation<S>(const Mat3<S>&, S);                                                      \
  template void axis_angle_to_matrix<S>(std::span<const Vec3<S>>, std::span<Mat3<S>>);                  \
  template void matrix_to_axis_angle<S>(std::span<const Mat3<S>>, std::span<Vec3<S>>);                  \
  template void r6d_to_matrix<S>(std::span<const Vec6<S>>, std::span<Mat3<S>>);                         \
  template void matrix_to_r6d<S>(std::span<const Mat3<S>>, std::span<Vec6<S>>);                         \
  template void quaternion_to_matrix<S>(std::span<const Vec4<S>>, std::span<Mat3<S>>);                  \
  template void matrix_to_quaternion<S>(std::span<const Mat3<S>>, std::span<Vec4<S>>);

ROBUSTCAP_INSTANTIATE_ROTATION(float)
ROBUSTCAP_INSTANTIATE_ROTATION(double)

#undef ROBUSTCAP_INSTANTIATE_ROTATION

}  // namespace robustcap::math
