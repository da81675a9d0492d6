// Rotation conversions by property (round trips, agreement between representations, known
// matrices), for float and double, including angles at and near 0 and pi.
#include "robustcap/math/rotation.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace robustcap::math {
namespace {

template <typename S> struct Tol;
template <> struct Tol<float> {
  static constexpr float round_trip = 1e-6f;
  static constexpr float loose = 1e-5f;
};
template <> struct Tol<double> {
  static constexpr double round_trip = 1e-12;
  static constexpr double loose = 1e-10;
};

template <typename S> S max_abs_diff(const Mat3<S>& a, const Mat3<S>& b) { return (a - b).cwiseAbs().maxCoeff(); }

template <typename S> Vec3<S> random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d v(n(rng), n(rng), n(rng));
  return v.normalized().cast<S>();
}

// Axis-angle vectors covering the hard cases: exactly 0 and pi, just above 0, just below pi, and
// uniformly random angles; random axes.
template <typename S> std::vector<Vec3<S>> test_axis_angles() {
  std::mt19937_64 rng(7);
  std::vector<Vec3<S>> out;
  out.push_back(Vec3<S>::Zero());
  const double pi = std::numbers::pi;
  const double special[] = {1e-12, 1e-8, 1e-6, 1e-4, 1e-2, 0.5, 1.0, 2.0, 3.0, pi - 1e-2, pi - 1e-4, pi - 1e-6, pi};
  for (double angle : special) {
    for (int k = 0; k < 8; ++k) out.push_back(random_unit<S>(rng) * static_cast<S>(angle));
    out.push_back(Vec3<S>(static_cast<S>(angle), 0, 0));
    out.push_back(Vec3<S>(0, static_cast<S>(angle), 0));
    out.push_back(Vec3<S>(0, 0, static_cast<S>(angle)));
  }
  std::uniform_real_distribution<double> u(0.0, pi);
  for (int k = 0; k < 200; ++k) out.push_back(random_unit<S>(rng) * static_cast<S>(u(rng)));
  return out;
}

// Reference Rodrigues in double through Eigen's AngleAxis.
Eigen::Matrix3d reference_matrix(const Eigen::Vector3d& aa) {
  const double angle = aa.norm();
  if (angle == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, aa / angle).toRotationMatrix();
}

template <typename S> class RotationTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(RotationTest, Scalars);

TYPED_TEST(RotationTest, SkewIsTheCrossProduct) {
  using S = TypeParam;
  const Vec3<S> a(S(0.3), S(-1.2), S(2.0)), b(S(-0.7), S(0.4), S(1.1));
  EXPECT_LT((skew(a) * b - a.cross(b)).norm(), Tol<S>::round_trip * 10);
  EXPECT_EQ(skew(a)(0, 1), -a.z());
  EXPECT_EQ(skew(a)(0, 2), a.y());
  EXPECT_EQ(skew(a)(1, 2), -a.x());
}

TYPED_TEST(RotationTest, RodriguesMatchesReferenceAndKnownMatrices) {
  using S = TypeParam;
  for (const auto& aa : test_axis_angles<S>()) {
    const Mat3<S> R = axis_angle_to_matrix(aa);
    const Eigen::Matrix3d expected = reference_matrix(aa.template cast<double>());
    EXPECT_LT((R.template cast<double>() - expected).cwiseAbs().maxCoeff(), Tol<S>::round_trip)
        << "angle " << aa.norm();
    EXPECT_TRUE(is_rotation(R, Tol<S>::loose));
  }
  // A quarter turn about +Z maps +X to +Y.
  const Mat3<S> Rz = axis_angle_to_matrix(Vec3<S>(0, 0, static_cast<S>(std::numbers::pi / 2)));
  EXPECT_LT((Rz * Vec3<S>(1, 0, 0) - Vec3<S>(0, 1, 0)).norm(), Tol<S>::round_trip);
  EXPECT_LT(max_abs_diff(Rz, rotation_z(static_cast<S>(std::numbers::pi / 2))), Tol<S>::round_trip);
  EXPECT_EQ(axis_angle_to_matrix(Vec3<S>(Vec3<S>::Zero())), Mat3<S>(Mat3<S>::Identity()));
}

TYPED_TEST(RotationTest, MatrixAxisAngleRoundTripIncludingZeroAndPi) {
  using S = TypeParam;
  for (const auto& aa : test_axis_angles<S>()) {
    const Mat3<S> R = axis_angle_to_matrix(aa);
    const Vec3<S> log = matrix_to_axis_angle(R);
    EXPECT_LE(log.norm(), static_cast<S>(std::numbers::pi) * (1 + Tol<S>::round_trip));
    // exp(log(R)) == R everywhere, also at pi where aa and -aa are the same rotation.
    EXPECT_LT(max_abs_diff(axis_angle_to_matrix(log), R), Tol<S>::round_trip) << "angle " << aa.norm();
    const S angle = aa.norm();
    if (angle < S(3.0)) {
      // Away from pi the log is unique; near 0 it must keep relative accuracy (a naive acos of the
      // trace returns 0 or a large error for tiny angles).
      EXPECT_LE((log - aa).norm(), Tol<S>::loose * std::max(angle, S(1e-30)) + Tol<S>::round_trip * angle)
          << "angle " << angle;
    }
  }
}

TYPED_TEST(RotationTest, LogIsAccurateNearPi) {
  using S = TypeParam;
  // Near pi, log(R) must recover the axis (a method dividing by sin(angle) loses it).
  std::mt19937_64 rng(11);
  for (double delta : {0.0, 1e-7, 1e-5, 1e-3}) {
    for (int k = 0; k < 20; ++k) {
      const Vec3<S> axis = random_unit<S>(rng);
      const S angle = static_cast<S>(std::numbers::pi - delta);
      const Vec3<S> log = matrix_to_axis_angle(axis_angle_to_matrix(Vec3<S>(axis * angle)));
      EXPECT_NEAR(log.norm(), angle, Tol<S>::loose);
      EXPECT_GT(std::abs(log.normalized().dot(axis)), S(1) - Tol<S>::loose);
    }
  }
}

TYPED_TEST(RotationTest, QuaternionConventionsAndRoundTrips) {
  using S = TypeParam;
  std::mt19937_64 rng(3);
  for (const auto& aa : test_axis_angles<S>()) {
    const Mat3<S> R = axis_angle_to_matrix(aa);
    const Vec4<S> q = axis_angle_to_quaternion(aa);
    EXPECT_NEAR(q.norm(), S(1), Tol<S>::round_trip);
    EXPECT_LT(max_abs_diff(quaternion_to_matrix(q), R), Tol<S>::round_trip);
    const Vec4<S> q_back = matrix_to_quaternion(R);
    EXPECT_GE(q_back[0], S(0));
    EXPECT_NEAR(q_back.norm(), S(1), Tol<S>::round_trip);
    EXPECT_LT(max_abs_diff(quaternion_to_matrix(q_back), R), Tol<S>::round_trip);
    // Same rotation: q and -q are both valid.
    EXPECT_GT(std::abs(q_back.dot(q)), S(1) - Tol<S>::loose);
    EXPECT_LT(max_abs_diff(axis_angle_to_matrix(quaternion_to_axis_angle(q)), R), Tol<S>::round_trip);
  }
  // The Hamilton matrix: Eigen's Quaternion uses the same convention.
  for (int k = 0; k < 50; ++k) {
    std::normal_distribution<double> n(0.0, 1.0);
    const Eigen::Vector4d raw(n(rng), n(rng), n(rng), n(rng));
    const Eigen::Quaterniond eq(raw[0], raw[1], raw[2], raw[3]);
    const Mat3<S> R = quaternion_to_matrix(Vec4<S>(raw.cast<S>() * S(2.5)));  // unnormalised input
    EXPECT_LT((R.template cast<double>() - eq.normalized().toRotationMatrix()).cwiseAbs().maxCoeff(),
              Tol<S>::round_trip * 2);
  }
  // 90 degrees about +Z: (cos 45, 0, 0, sin 45).
  const S h = static_cast<S>(std::sqrt(0.5));
  EXPECT_LT(max_abs_diff(quaternion_to_matrix(Vec4<S>(h, 0, 0, h)), rotation_z(static_cast<S>(std::numbers::pi / 2))),
            Tol<S>::round_trip);
}

TYPED_TEST(RotationTest, QuaternionProductIsMatrixProduct) {
  using S = TypeParam;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, std::numbers::pi);
  for (int k = 0; k < 100; ++k) {
    const Vec4<S> a = axis_angle_to_quaternion(Vec3<S>(random_unit<S>(rng) * static_cast<S>(u(rng))));
    const Vec4<S> b = axis_angle_to_quaternion(Vec3<S>(random_unit<S>(rng) * static_cast<S>(u(rng))));
    EXPECT_LT(max_abs_diff(quaternion_to_matrix(quaternion_multiply(a, b)),
                           Mat3<S>(quaternion_to_matrix(a) * quaternion_to_matrix(b))),
              Tol<S>::round_trip * 2);
  }
  const Vec4<S> i(0, 1, 0, 0), j(0, 0, 1, 0), k(0, 0, 0, 1);
  EXPECT_EQ(quaternion_multiply(i, j), k);  // Hamilton: ij = k
  EXPECT_EQ(quaternion_multiply(j, i), Vec4<S>(-k));
}

TYPED_TEST(RotationTest, R6dUsesTheFirstTwoColumns) {
  using S = TypeParam;
  // Rz(90) = [[0,-1,0],[1,0,0],[0,0,1]]: column 0 = (0,1,0), column 1 = (-1,0,0).
  const Mat3<S> Rz = rotation_z(static_cast<S>(std::numbers::pi / 2));
  const Vec6<S> r = matrix_to_r6d(Rz);
  Vec6<S> expected;
  expected << 0, 1, 0, -1, 0, 0;
  EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), Tol<S>::round_trip);
  // A known non-symmetric matrix, elementwise.
  Mat3<S> M;
  M << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  Vec6<S> m6;
  m6 << 1, 4, 7, 2, 5, 8;
  EXPECT_EQ(matrix_to_r6d(M), m6);

  for (const auto& aa : test_axis_angles<S>()) {
    const Mat3<S> R = axis_angle_to_matrix(aa);
    EXPECT_LT(max_abs_diff(r6d_to_matrix(matrix_to_r6d(R)), R), Tol<S>::round_trip * 2);
  }
}

TYPED_TEST(RotationTest, R6dGramSchmidtAndNaNs) {
  using S = TypeParam;
  Vec6<S> r;
  r << 2, 0, 0, 1, 3, 0;  // column 0 scaled, column 1 not orthogonal
  EXPECT_LT(max_abs_diff(r6d_to_matrix(r), Mat3<S>(Mat3<S>::Identity())), Tol<S>::round_trip);
  r << 0, 0, 5, 0, 1, 1;  // c0 = +Z, c1 = +Y after removing the Z part, c2 = Z x Y = -X
  Mat3<S> expected;
  expected << 0, 0, -1, 0, 1, 0, 1, 0, 0;
  EXPECT_LT(max_abs_diff(r6d_to_matrix(r), expected), Tol<S>::round_trip);
  // All-zero input: every column is 0/0 = NaN, replaced by 0.
  EXPECT_EQ(r6d_to_matrix(Vec6<S>(Vec6<S>::Zero())), Mat3<S>(Mat3<S>::Zero()));
  // Parallel columns: c0 is fine, c1 and c2 become 0.
  r << 1, 0, 0, 2, 0, 0;
  Mat3<S> parallel = Mat3<S>::Zero();
  parallel(0, 0) = 1;
  EXPECT_EQ(r6d_to_matrix(r), parallel);
  // NaN input entries propagate to NaN and are zeroed as well.
  r << std::numeric_limits<S>::quiet_NaN(), 0, 0, 0, 1, 0;
  EXPECT_TRUE(r6d_to_matrix(r).allFinite());
}

TYPED_TEST(RotationTest, EulerRoundTripInAllSixOrders) {
  using S = TypeParam;
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> outer(-std::numbers::pi + 1e-3, std::numbers::pi - 1e-3);
  std::uniform_real_distribution<double> middle(-std::numbers::pi / 2 + 1e-3, std::numbers::pi / 2 - 1e-3);
  for (int o = 0; o < 6; ++o) {
    const auto order = static_cast<EulerOrder>(o);
    for (int k = 0; k < 200; ++k) {
      const Vec3<S> angles(static_cast<S>(outer(rng)), static_cast<S>(middle(rng)), static_cast<S>(outer(rng)));
      const Mat3<S> R = euler_to_matrix(angles, order);
      // Definition: R = R_first(a0) R_second(a1) R_third(a2).
      Mat3<S> expected = Mat3<S>::Identity();
      for (int c = 0; c < 3; ++c) {
        const int axis = euler_axis(order, c);
        expected = expected * (axis == 0 ? rotation_x(angles[c]) : axis == 1 ? rotation_y(angles[c]) : rotation_z(angles[c]));
      }
      EXPECT_LT(max_abs_diff(R, expected), Tol<S>::round_trip);
      const Vec3<S> back = matrix_to_euler(R, order);
      EXPECT_LT((back - angles).cwiseAbs().maxCoeff(), Tol<S>::loose * 10) << to_string(order);
    }
    // Gimbal lock: the middle angle at +-90 degrees; the first angle takes the shared rotation and
    // the decomposition still reproduces the matrix.
    for (double mid : {std::numbers::pi / 2, -std::numbers::pi / 2}) {
      const Vec3<S> angles(S(0.4), static_cast<S>(mid), S(-0.3));
      const Mat3<S> R = euler_to_matrix(angles, order);
      const Vec3<S> back = matrix_to_euler(R, order);
      EXPECT_EQ(back[2], S(0)) << to_string(order);
      EXPECT_NEAR(back[1], static_cast<S>(mid), Tol<S>::loose * 100);
      EXPECT_LT(max_abs_diff(euler_to_matrix(back, order), R), Tol<S>::loose * 10) << to_string(order);
    }
  }
}

TYPED_TEST(RotationTest, EulerKnownBvhExample) {
  using S = TypeParam;
  // "Zrotation 90 Xrotation 90 Yrotation 0": R = Rz(90) Rx(90) = [[0,0,1],[1,0,0],[0,1,0]];
  // it sends +X to +Y (the intrinsic X axis is already the world Y axis when X turns).
  const S quarter = static_cast<S>(std::numbers::pi / 2);
  Mat3<S> expected;
  expected << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  const Mat3<S> R = euler_to_matrix(Vec3<S>(quarter, quarter, 0), EulerOrder::kZXY);
  EXPECT_LT(max_abs_diff(R, expected), Tol<S>::round_trip);
  // A single channel is a plain axis rotation whatever its position.
  const Mat3<S> only_y = euler_to_matrix(Vec3<S>(0, 0, S(0.7)), EulerOrder::kZXY);
  EXPECT_LT(max_abs_diff(only_y, rotation_y(S(0.7))), Tol<S>::round_trip);
}

TEST(EulerOrder, NamesParseAndAxes) {
  for (int o = 0; o < 6; ++o) {
    const auto order = static_cast<EulerOrder>(o);
    EulerOrder parsed{};
    ASSERT_TRUE(parse_euler_order(to_string(order), parsed));
    EXPECT_EQ(parsed, order);
    const std::string_view name = to_string(order);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(euler_axis(order, c), name[c] - 'X');
  }
  EulerOrder parsed{};
  EXPECT_TRUE(parse_euler_order("zxy", parsed));
  EXPECT_EQ(parsed, EulerOrder::kZXY);
  EXPECT_FALSE(parse_euler_order("XYX", parsed));
  EXPECT_FALSE(parse_euler_order("XY", parsed));
  EXPECT_FALSE(parse_euler_order("XYZW", parsed));
  EXPECT_FALSE(parse_euler_order("", parsed));
}

TYPED_TEST(RotationTest, QuaternionMeanOfNoisyCopies) {
  using S = TypeParam;
  std::mt19937_64 rng(17);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::bernoulli_distribution flip(0.5);
  for (int trial = 0; trial < 20; ++trial) {
    const Vec4<S> truth = axis_angle_to_quaternion(Vec3<S>(random_unit<S>(rng) * S(2.5)));
    std::vector<Vec4<S>> copies;
    for (int k = 0; k < 200; ++k) {
      Vec4<S> q = truth + Vec4<S>(static_cast<S>(noise(rng)), static_cast<S>(noise(rng)), static_cast<S>(noise(rng)),
                                  static_cast<S>(noise(rng)));
      q.normalize();
      if (flip(rng)) q = -q;  // the same rotation: the mean must not cancel
      copies.push_back(q);
    }
    const Vec4<S> mean = quaternion_mean(std::span<const Vec4<S>>(copies));
    EXPECT_NEAR(mean.norm(), S(1), Tol<S>::round_trip);
    EXPECT_GT(std::abs(mean.dot(truth)), S(0.999));
  }
  // Identical rotations with mixed signs average to that rotation exactly, with the sign that makes
  // the dominant component positive.
  const Vec4<S> q = Vec4<S>(S(0.1), S(-0.7), S(0.5), S(0.3)).normalized();
  const std::array<Vec4<S>, 3> same = {q, Vec4<S>(-q), q};
  const Vec4<S> mean = quaternion_mean(std::span<const Vec4<S>>(same));
  EXPECT_LT((mean - (-q)).norm(), Tol<S>::round_trip);  // component 1 (x) dominates and is negative in q
}

TYPED_TEST(RotationTest, SlerpEndpointsMidpointAndShortestArc) {
  using S = TypeParam;
  const Vec4<S> q0 = axis_angle_to_quaternion(Vec3<S>(0, 0, S(0.2)));
  const Vec4<S> q1 = axis_angle_to_quaternion(Vec3<S>(0, 0, S(1.4)));
  EXPECT_LT((slerp(q0, q1, S(0)) - q0).norm(), Tol<S>::round_trip);
  EXPECT_LT((slerp(q0, q1, S(1)) - q1).norm(), Tol<S>::round_trip);
  const Vec4<S> mid = slerp(q0, q1, S(0.5));
  EXPECT_LT(max_abs_diff(quaternion_to_matrix(mid), rotation_z(S(0.8))), Tol<S>::round_trip);
  EXPECT_NEAR(mid.norm(), S(1), Tol<S>::round_trip);
  // -q1 is the same rotation: the path must still be the short one through 0.8 rad.
  const Vec4<S> mid_flipped = slerp(q0, Vec4<S>(-q1), S(0.5));
  EXPECT_LT(max_abs_diff(quaternion_to_matrix(mid_flipped), rotation_z(S(0.8))), Tol<S>::round_trip);
  // Constant angular speed: t = 0.25 is a quarter of the way.
  EXPECT_LT(max_abs_diff(quaternion_to_matrix(slerp(q0, q1, S(0.25))), rotation_z(S(0.5))), Tol<S>::round_trip);
  // Nearly identical inputs do not divide by zero.
  const Vec4<S> near = axis_angle_to_quaternion(Vec3<S>(0, 0, S(0.2) + S(1e-7)));
  EXPECT_TRUE(slerp(q0, near, S(0.5)).allFinite());
  EXPECT_EQ(lerp(S(2), S(4), S(1.5)), S(5));  // unclamped
}

TYPED_TEST(RotationTest, RandomRotationStaysInItsRanges) {
  using S = TypeParam;
  std::mt19937_64 rng(19);
  const AngleRangeDeg yaw{-30, 60}, pitch{-20, 10}, roll{5, 15};
  constexpr double kRadToDeg = 180.0 / std::numbers::pi;
  double min_yaw = 1e9, max_yaw = -1e9;
  for (int k = 0; k < 2000; ++k) {
    const Mat3<S> R = random_rotation<S>(yaw, pitch, roll, rng);
    ASSERT_TRUE(is_rotation(R, Tol<S>::loose));
    // R = R_Y(yaw) R_X(pitch) R_Z(roll) is exactly the YXZ Euler order.
    const Vec3<double> angles = matrix_to_euler(Mat3<double>(R.template cast<double>()), EulerOrder::kYXZ) * kRadToDeg;
    const double eps = 1e-3;
    EXPECT_GE(angles[0], yaw.lo - eps);
    EXPECT_LE(angles[0], yaw.hi + eps);
    EXPECT_GE(angles[1], pitch.lo - eps);
    EXPECT_LE(angles[1], pitch.hi + eps);
    EXPECT_GE(angles[2], roll.lo - eps);
    EXPECT_LE(angles[2], roll.hi + eps);
    min_yaw = std::min(min_yaw, angles[0]);
    max_yaw = std::max(max_yaw, angles[0]);
  }
  // The draws cover the range rather than sitting at one point.
  EXPECT_LT(min_yaw, -25);
  EXPECT_GT(max_yaw, 55);
  // Reproducible from the seed.
  std::mt19937_64 a(99), b(99);
  EXPECT_EQ(random_rotation<S>(yaw, pitch, roll, a), random_rotation<S>(yaw, pitch, roll, b));
  // A degenerate range gives that angle.
  std::mt19937_64 c(1);
  const Mat3<S> fixed = random_rotation<S>({90, 90}, {0, 0}, {0, 0}, c);
  EXPECT_LT(max_abs_diff(fixed, rotation_y(static_cast<S>(std::numbers::pi / 2))), Tol<S>::round_trip);
}

TYPED_TEST(RotationTest, OrthonormalizeAngleBetweenAndIsRotation) {
  using S = TypeParam;
  std::mt19937_64 rng(23);
  std::normal_distribution<double> n(0.0, 1e-3);
  for (int k = 0; k < 50; ++k) {
    const Mat3<S> R = axis_angle_to_matrix(Vec3<S>(random_unit<S>(rng) * S(1.3)));
    Mat3<S> noisy = R;
    for (int e = 0; e < 9; ++e) noisy.data()[e] += static_cast<S>(n(rng));
    EXPECT_FALSE(is_rotation(noisy, S(1e-5)));
    const Mat3<S> fixed = orthonormalize(noisy);
    EXPECT_TRUE(is_rotation(fixed, Tol<S>::loose));
    EXPECT_LT(max_abs_diff(fixed, R), S(1e-2));
  }
  // A reflection is projected to a proper rotation (det +1).
  Mat3<S> reflection = Mat3<S>::Identity();
  reflection(2, 2) = -1;
  EXPECT_NEAR(orthonormalize(reflection).determinant(), S(1), Tol<S>::loose);
  EXPECT_FALSE(is_rotation(reflection, S(1e-3)));

  EXPECT_NEAR(rotation_angle_between(rotation_z(S(0.3)), rotation_z(S(1.0))), S(0.7), Tol<S>::loose);
  EXPECT_NEAR(rotation_angle_between(Mat3<S>(Mat3<S>::Identity()), rotation_x(static_cast<S>(std::numbers::pi))),
              static_cast<S>(std::numbers::pi), Tol<S>::loose);
  EXPECT_NEAR(rotation_angle_between(rotation_y(S(0.5)), rotation_y(S(0.5))), S(0), Tol<S>::loose);
}

TYPED_TEST(RotationTest, BatchFormsMatchSingleForms) {
  using S = TypeParam;
  const std::vector<Vec3<S>> aa = test_axis_angles<S>();
  std::vector<Mat3<S>> R(aa.size());
  axis_angle_to_matrix(std::span<const Vec3<S>>(aa), std::span<Mat3<S>>(R));
  std::vector<Vec3<S>> log(aa.size());
  matrix_to_axis_angle(std::span<const Mat3<S>>(R), std::span<Vec3<S>>(log));
  std::vector<Vec6<S>> r6(aa.size());
  matrix_to_r6d(std::span<const Mat3<S>>(R), std::span<Vec6<S>>(r6));
  std::vector<Mat3<S>> from6(aa.size());
  r6d_to_matrix(std::span<const Vec6<S>>(r6), std::span<Mat3<S>>(from6));
  std::vector<Vec4<S>> q(aa.size());
  matrix_to_quaternion(std::span<const Mat3<S>>(R), std::span<Vec4<S>>(q));
  std::vector<Mat3<S>> fromq(aa.size());
  quaternion_to_matrix(std::span<const Vec4<S>>(q), std::span<Mat3<S>>(fromq));
  for (std::size_t i = 0; i < aa.size(); ++i) {
    EXPECT_EQ(R[i], axis_angle_to_matrix(aa[i]));
    EXPECT_EQ(log[i], matrix_to_axis_angle(R[i]));
    EXPECT_EQ(r6[i], matrix_to_r6d(R[i]));
    EXPECT_EQ(from6[i], r6d_to_matrix(r6[i]));
    EXPECT_EQ(q[i], matrix_to_quaternion(R[i]));
    EXPECT_EQ(fromq[i], quaternion_to_matrix(q[i]));
  }
}

}  // namespace
}  // namespace robustcap::math
