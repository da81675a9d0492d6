#pragma once
// Rotation conversions with the method's exact conventions (spec §0, §2).
//
// Rotation matrices act on column vectors: x_a = a_R_b * x_b. Quaternions are (w, x, y, z) and are
// normalised before conversion. 6D is the first two columns of the matrix, column 0 first:
// (R00, R10, R20, R01, R11, R21). Every function is defined for float and double.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <random>
#include <span>
#include <string_view>

namespace robustcap::math {

template <typename S> using Vec3 = Eigen::Matrix<S, 3, 1>;
template <typename S> using Vec4 = Eigen::Matrix<S, 4, 1>;  // quaternion (w, x, y, z)
template <typename S> using Vec6 = Eigen::Matrix<S, 6, 1>;
template <typename S> using Mat3 = Eigen::Matrix<S, 3, 3, Eigen::RowMajor>;  // row-major as stored in files

using Vec3f = Vec3<float>;
using Vec4f = Vec4<float>;
using Vec6f = Vec6<float>;
using Mat3f = Mat3<float>;
using Vec3d = Vec3<double>;
using Vec4d = Vec4<double>;
using Mat3d = Mat3<double>;

// [k]x: the cross-product matrix, [[0,-z,y],[z,0,-x],[-y,x,0]].
template <typename S> Mat3<S> skew(const Vec3<S>& k);

// Rodrigues: R = cos(t) I + (1 - cos(t)) k k^T + sin(t) [k]x, t = |a|, k = a / t (identity for a = 0).
template <typename S> Mat3<S> axis_angle_to_matrix(const Vec3<S>& axis_angle);
// Log map; the angle is in [0, pi]. Accurate near 0 and near pi.
template <typename S> Vec3<S> matrix_to_axis_angle(const Mat3<S>& R);

template <typename S> Mat3<S> quaternion_to_matrix(const Vec4<S>& wxyz);
// Unit quaternion with w >= 0.
template <typename S> Vec4<S> matrix_to_quaternion(const Mat3<S>& R);
template <typename S> Vec4<S> axis_angle_to_quaternion(const Vec3<S>& axis_angle);
template <typename S> Vec3<S> quaternion_to_axis_angle(const Vec4<S>& wxyz);
// Hamilton product a * b.
template <typename S> Vec4<S> quaternion_multiply(const Vec4<S>& a, const Vec4<S>& b);

// Spec §2 r6d_to_rotation_matrix: c0 = a/|a|, c1 = normalize(b - (c0.b) c0), c2 = c0 x c1,
// R = [c0 c1 c2] as columns; any NaN entry becomes 0.
template <typename S> Mat3<S> r6d_to_matrix(const Vec6<S>& r6d);
template <typename S> Vec6<S> matrix_to_r6d(const Mat3<S>& R);

// Euler angles as BVH channels use them: the order names the channels in file order, and the
// rotation is R = R_first(a0) * R_second(a1) * R_third(a2) (each channel rotates about the axis of
// the frame produced by the channels before it). kZXY means "Zrotation Xrotation Yrotation".
enum class EulerOrder : std::uint8_t { kXYZ, kXZY, kYXZ, kYZX, kZXY, kZYX };
std::string_view to_string(EulerOrder order) noexcept;  // "XYZ" ...
// Parses "XYZ", "zxy" ...; returns false for anything else.
bool parse_euler_order(std::string_view text, EulerOrder& order) noexcept;
// The axis index (0 = X, 1 = Y, 2 = Z) of channel i of the order.
int euler_axis(EulerOrder order, int i) noexcept;
// angles_rad[i] is the angle of channel i.
template <typename S> Mat3<S> euler_to_matrix(const Vec3<S>& angles_rad, EulerOrder order);
// Inverse of euler_to_matrix; the middle angle is in [-pi/2, pi/2]. At gimbal lock the first angle
// takes the whole rotation about the shared axis.
template <typename S> Vec3<S> matrix_to_euler(const Mat3<S>& R, EulerOrder order);

// R_X, R_Y, R_Z of an angle in radians.
template <typename S> Mat3<S> rotation_x(S angle_rad);
template <typename S> Mat3<S> rotation_y(S angle_rad);
template <typename S> Mat3<S> rotation_z(S angle_rad);

// Spec §2 random constrained rotation: yaw, pitch, roll uniform in [lo, hi] degrees;
// R = R_Y(yaw) * R_X(pitch) * R_Z(roll).
struct AngleRangeDeg {
  double lo = 0;
  double hi = 0;
};
template <typename S>
Mat3<S> random_rotation(AngleRangeDeg yaw, AngleRangeDeg pitch, AngleRangeDeg roll, std::mt19937_64& rng);

// Shortest-arc spherical interpolation of unit quaternions, t in [0, 1].
template <typename S> Vec4<S> slerp(const Vec4<S>& q0, const Vec4<S>& q1, S t);
// lerp(a, b, t) = a (1 - t) + b t, unclamped (spec §0).
template <typename T, typename S> T lerp(const T& a, const T& b, S t) { return a * (S(1) - t) + b * t; }
// Spec §2 quaternion mean: flip each quaternion by the sign of component j*, where j* maximises the
// mean absolute value over the 4 components; average; normalise.
template <typename S> Vec4<S> quaternion_mean(std::span<const Vec4<S>> quaternions);

// Geodesic angle between two rotations, radians in [0, pi].
template <typename S> S rotation_angle_between(const Mat3<S>& a, const Mat3<S>& b);
// Nearest rotation (SVD projection, det +1).
template <typename S> Mat3<S> orthonormalize(const Mat3<S>& M);
// |R^T R - I| and det checks: true when R is a rotation within tol.
template <typename S> bool is_rotation(const Mat3<S>& R, S tol);

// Batch forms over spans of frames; in and out must have equal sizes.
template <typename S>
void axis_angle_to_matrix(std::span<const Vec3<S>> in, std::span<Mat3<S>> out);
template <typename S>
void matrix_to_axis_angle(std::span<const Mat3<S>> in, std::span<Vec3<S>> out);
template <typename S>
void r6d_to_matrix(std::span<const Vec6<S>> in, std::span<Mat3<S>> out);
template <typename S>
void matrix_to_r6d(std::span<const Mat3<S>> in, std::span<Vec6<S>> out);
template <typename S>
void quaternion_to_matrix(std::span<const Vec4<S>> in, std::span<Mat3<S>> out);
template <typename S>
void matrix_to_quaternion(std::span<const Mat3<S>> in, std::span<Vec4<S>> out);

}  // namespace robustcap::math
