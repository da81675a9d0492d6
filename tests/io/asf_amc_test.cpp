// ASF/AMC readers: units, axes, dofs, limits, hierarchy order, comments, and every malformed case.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/io/asf_amc.h"

#include "io/broken_file.h"

namespace robustcap::io {
namespace {

const std::string kData = ROBUSTCAP_TEST_DATA_DIR "/motion/";
const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";
constexpr double kDeg = std::numbers::pi / 180.0;

TEST(AsfReader, ParsesUnitsBonesAndHierarchy) {
  const AsfSkeleton s = read_asf(kData + "tiny.asf");
  EXPECT_EQ(s.name, "tiny");
  EXPECT_DOUBLE_EQ(s.length_unit, 0.45);
  EXPECT_TRUE(s.angles_in_degrees);
  ASSERT_EQ(s.bones.size(), 3u);
  // Parents first: lfemur and lowerback hang off the root, ltibia off lfemur.
  EXPECT_EQ(s.bones[0].name, "lfemur");
  EXPECT_EQ(s.bones[1].name, "lowerback");
  EXPECT_EQ(s.bones[2].name, "ltibia");
  EXPECT_EQ(s.bones[2].parent, 0);
  EXPECT_EQ(s.bones[1].parent, -1);
  EXPECT_DOUBLE_EQ(s.bones[2].length, 7.5);
  EXPECT_NEAR(s.bones[0].axis_rad.z(), 20 * kDeg, 1e-12);
  ASSERT_EQ(s.bones[0].dofs.size(), 3u);
  EXPECT_EQ(s.bones[0].dofs[1], AsfDof::kRy);
  ASSERT_EQ(s.bones[0].limits.size(), 3u);
  EXPECT_NEAR(s.bones[0].limits[0].first, -160 * kDeg, 1e-12);
  EXPECT_NEAR(s.bones[0].limits[2].second, 70 * kDeg, 1e-12);
  EXPECT_EQ(s.root_order.size(), 6u);
}

TEST(AsfRotation, FirstLetterIsAppliedFirst) {
  const Eigen::Vector3d angles(0.3, -0.4, 0.5);
  const math::Mat3d expected = math::rotation_z(0.5) * math::rotation_y(-0.4) * math::rotation_x(0.3);
  EXPECT_TRUE(asf_rotation(angles, "XYZ").isApprox(expected, 1e-12));
  const math::Mat3d zyx = math::rotation_x(0.3) * math::rotation_y(-0.4) * math::rotation_z(0.5);
  EXPECT_TRUE(asf_rotation(angles, "ZYX").isApprox(zyx, 1e-12));
}

TEST(AmcReader, ReadsFramesInAnyBoneOrderWithComments) {
  const AsfSkeleton s = read_asf(kData + "tiny.asf");
  const AmcMotion m = read_amc(kData + "tiny.amc", s);
  ASSERT_EQ(m.frames, 3);
  EXPECT_EQ(m.values_per_frame, 6 + 3 + 3 + 1);
  // Frame 2 lists ltibia before lfemur.
  const double* f1 = m.frame(1);
  EXPECT_DOUBLE_EQ(f1[0], 1.5);
  EXPECT_NEAR(f1[4], 90 * kDeg, 1e-12);
  EXPECT_NEAR(f1[m.bone_first_value[0]], 12 * kDeg, 1e-12);
  EXPECT_NEAR(f1[m.bone_first_value[2]], 25 * kDeg, 1e-12);
  EXPECT_NEAR(f1[m.bone_first_value[1] + 2], 6 * kDeg, 1e-12);
  EXPECT_EQ(m.frame_numbers.front(), 1);
}

TEST(AmcReader, ReadsBothCmuTakes) {
  const AsfSkeleton s01 = read_asf(kCmu + "01.asf");
  EXPECT_EQ(s01.bones.size(), 30u);
  EXPECT_EQ(read_amc(kCmu + "01_01.amc", s01).frames, 2751);
  const AsfSkeleton s11 = read_asf(kCmu + "11.asf");
  EXPECT_EQ(read_amc(kCmu + "11_01.amc", s11).frames, 597);
}

using testing::BrokenCase;

class AsfAmcBroken : public ::testing::TestWithParam<BrokenCase> {};

TEST_P(AsfAmcBroken, FailsWithFileLineAndReason) {
  const BrokenCase& c = GetParam();
  const std::string path = kData + "broken/" + c.file;
  testing::expect_read_fails(c, [&] {
    if (std::string(c.file).ends_with(".asf")) {
      read_asf(path);
    } else {
      read_amc(path, read_asf(kData + "tiny.asf"));
    }
  });
}

INSTANTIATE_TEST_SUITE_P(
    Cases, AsfAmcBroken,
    ::testing::Values(
        BrokenCase{"asf_unknown_keyword.asf", ErrorKind::kFormat, "asf_unknown_keyword.asf:32:",
                   "unknown keyword 'lenght' in bone 'ltibia'"},
        BrokenCase{"asf_non_numeric.asf", ErrorKind::kFormat, "asf_non_numeric.asf:32:", "got 'seven'"},
        BrokenCase{"asf_truncated.asf", ErrorKind::kFormat, "asf_truncated.asf:", "truncated"},
        BrokenCase{"asf_limits_before_dof.asf", ErrorKind::kFormat, "asf_limits_before_dof.asf:43:",
                   "bone 'lowerback': 'limits' before a 'dof' line"},
        BrokenCase{"amc_wrong_count.amc", ErrorKind::kFormat, "amc_wrong_count.amc:12:",
                   "bone 'ltibia': expected 1 values, got 2"},
        BrokenCase{"amc_unknown_bone.amc", ErrorKind::kFormat, "amc_unknown_bone.amc:12:", "unknown bone 'lknee'"},
        BrokenCase{"amc_missing_channels.amc", ErrorKind::kMissing, "amc_missing_channels.amc:15:",
                   "missing channels of bone 'ltibia'"},
        BrokenCase{"amc_non_numeric.amc", ErrorKind::kFormat, "amc_non_numeric.amc:12:", "got 'x25'"},
        BrokenCase{"amc_nan.amc", ErrorKind::kValue, "amc_nan.amc:12:", "expected a finite number"},
        BrokenCase{"amc_frame_count.amc", ErrorKind::kFormat, "amc_frame_count.amc:16:",
                   "expected frame 3, got 4"},
        BrokenCase{"amc_truncated.amc", ErrorKind::kFormat, "amc_truncated.amc:", "truncated"},
        BrokenCase{"amc_unknown_keyword.amc", ErrorKind::kFormat, "amc_unknown_keyword.amc:4:",
                   "unknown keyword ':DEGREEZ'"}));

}  // namespace
}  // namespace robustcap::io
