// Source skeletons, units, rest-frame detection, flavours and retargeting of every CMU clip.
#include <gtest/gtest.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/retarget.h"
#include "robustcap/motion/source_skeleton.h"

namespace robustcap::motion {
namespace {

const std::string kData = ROBUSTCAP_TEST_DATA_DIR "/motion/";
const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";
constexpr double kDeg = std::numbers::pi / 180.0;

// data/cmu clips by name; "*_start.bvh" are the corpus excerpts of tests/data/motion/corpus.
SourceSkeleton load_source(const std::string& file, SourceOptions options = {}) {
  if (file.ends_with("_start.bvh")) return source_from_bvh(io::read_bvh(kData + "corpus/" + file), options);
  if (file.ends_with(".amc")) {
    const std::string asf = file.substr(0, file.find('_')) + ".asf";
    const io::AsfSkeleton s = io::read_asf(kCmu + asf);
    return source_from_asf_amc(s, io::read_amc(kCmu + file, s), options);
  }
  return source_from_bvh(io::read_bvh(kCmu + file), options);
}

TEST(SourceSkeleton, BvhForwardKinematicsMatchesHandComputation) {
  SourceOptions options;
  options.unit = LengthUnit::kCentimetres;
  const SourceSkeleton s = source_from_bvh(io::read_bvh(kData + "tiny.bvh"), options);
  std::vector<Mat3d> G(s.joints());
  std::vector<Vec3d> P(s.joints());
  s.world_pose(1, G, P);
  // Frame 1: root at (1.5, 2, 3) cm, rotation channels Y X Z = 11 21 31 degrees.
  const Mat3d R0 = math::rotation_y(11 * kDeg) * math::rotation_x(21 * kDeg) * math::rotation_z(31 * kDeg);
  const Mat3d R1 = math::rotation_x(1 * kDeg) * math::rotation_z(2 * kDeg) * math::rotation_y(3 * kDeg);
  EXPECT_TRUE(P[0].isApprox(Vec3d(0.015, 0.02, 0.03), 1e-12));
  EXPECT_TRUE(G[0].isApprox(R0, 1e-12));
  EXPECT_TRUE(P[1].isApprox(P[0] + R0 * Vec3d(0, 0.10, 0), 1e-12));
  EXPECT_TRUE(P[2].isApprox(P[1] + R0 * R1 * Vec3d(0, 0.05, 0.01), 1e-12));
  EXPECT_TRUE(P[3].isApprox(P[0] + R0 * Vec3d(0.02, -0.01, 0), 1e-12));
}

TEST(SourceSkeleton, AsfAmcAndBvhOfTheSameTakeAgree) {
  // 01_01.bvh is a MotionBuilder conversion of 01_01.amc (plus a rest-pose first frame): after
  // dropping it, corresponding joints must coincide in the world.
  const SourceSkeleton bvh = load_source("01_01.bvh");
  const SourceSkeleton amc = load_source("01_01.amc");
  ASSERT_TRUE(bvh.dropped_rest_frame);
  ASSERT_EQ(bvh.frames, amc.frames);
  // The lower body and spine joints correspond one to one. The conversion hangs the neck and the
  // collars from the thorax's start instead of its end (a constant thorax-length shift), so above
  // the thorax compare bone vectors instead.
  const std::pair<const char*, const char*> joints[] = {{"LeftLeg", "ltibia"},   {"RightFoot", "rfoot"},
                                                        {"LeftUpLeg", "lfemur"}, {"Spine1", "thorax"},
                                                        {"Spine", "upperback"},  {"RightToeBase", "rtoes"}};
  struct BonePair {
    const char *bvh_from, *bvh_to, *asf_from, *asf_to;
  };
  const BonePair bones[] = {{"LeftArm", "LeftForeArm", "lhumerus", "lradius"},
                            {"RightForeArm", "RightHand", "rradius", "rwrist"},
                            {"Neck1", "Head", "upperneck", "head"}};
  std::vector<Mat3d> Gb(bvh.joints()), Ga(amc.joints());
  std::vector<Vec3d> Pb(bvh.joints()), Pa(amc.joints());
  double worst = 0, worst_bone = 0;
  for (int f = 0; f < bvh.frames; f += 7) {
    bvh.world_pose(f, Gb, Pb);
    amc.world_pose(f, Ga, Pa);
    for (auto [b, a] : joints) worst = std::max(worst, (Pb[bvh.find(b)] - Pa[amc.find(a)]).norm());
    for (const BonePair& p : bones) {
      const Vec3d vb = Pb[bvh.find(p.bvh_to)] - Pb[bvh.find(p.bvh_from)];
      const Vec3d va = Pa[amc.find(p.asf_to)] - Pa[amc.find(p.asf_from)];
      worst_bone = std::max(worst_bone, (vb - va).norm());
    }
  }
  EXPECT_LT(worst_bone, 0.001) << "metres";
  EXPECT_LT(worst, 0.001) << "metres";
}

TEST(SourceSkeleton, GuessesCmuUnitAndReportsIt) {
  const SourceSkeleton s = load_source("02_01.bvh");
  EXPECT_NEAR(s.metres_per_unit, 0.0254 / 0.45, 1e-12);
  EXPECT_NE(s.unit_description.find("cmu"), std::string::npos);
  EXPECT_EQ(guess_length_unit(1.7), LengthUnit::kMetres);
  EXPECT_EQ(guess_length_unit(175), LengthUnit::kCentimetres);
  EXPECT_EQ(guess_length_unit(1650), LengthUnit::kMillimetres);
  EXPECT_EQ(guess_length_unit(68), LengthUnit::kInches);
  EXPECT_EQ(guess_length_unit(31), LengthUnit::kCmu);
  LengthUnit u;
  EXPECT_TRUE(parse_length_unit("inches", u));
  EXPECT_EQ(u, LengthUnit::kInches);
  EXPECT_FALSE(parse_length_unit("furlongs", u));
}

TEST(SourceSkeleton, DropsOnlyTheMotionBuilderRestFrame) {
  const io::BvhFile f0101 = io::read_bvh(kCmu + "01_01.bvh");
  EXPECT_TRUE(is_rest_pose_frame(f0101, 0));
  EXPECT_FALSE(is_rest_pose_frame(f0101, 1));
  EXPECT_EQ(source_from_bvh(f0101).frames, 2751);
  SourceOptions keep;
  keep.keep_rest_frame = true;
  const SourceSkeleton kept = source_from_bvh(f0101, keep);
  EXPECT_EQ(kept.frames, 2752);
  EXPECT_FALSE(kept.dropped_rest_frame);
  for (const char* clip : {"02_01.bvh", "05_06.bvh", "131_01.bvh", "131_02.bvh", "131_03.bvh"}) {
    SCOPED_TRACE(clip);
    const io::BvhFile f = io::read_bvh(kCmu + clip);
    EXPECT_FALSE(is_rest_pose_frame(f, 0));
    EXPECT_EQ(source_from_bvh(f).frames, f.frames);
  }
}

// CMU 07_12 and 09_10 hold all-zero frames right after the T-pose (the corpus README): they are
// dropped, and the T-pose is still recognised across them.
TEST(SourceSkeleton, DropsAllZeroFramesAndTheRestPoseBeforeThem) {
  for (const auto& [clip, zeros] : {std::pair{"07_12_start.bvh", 1}, std::pair{"09_10_start.bvh", 4}}) {
    SCOPED_TRACE(clip);
    const io::BvhFile f = io::read_bvh(kData + "corpus/" + clip);
    ASSERT_FALSE(is_zero_frame(f, 0));
    for (int k = 1; k <= zeros; ++k) EXPECT_TRUE(is_zero_frame(f, k));
    EXPECT_FALSE(is_zero_frame(f, zeros + 1));
    EXPECT_TRUE(is_rest_pose_frame(f, 0));
    const SourceSkeleton s = source_from_bvh(f);
    EXPECT_EQ(s.dropped_zero_frames, zeros);
    EXPECT_TRUE(s.dropped_rest_frame);
    EXPECT_EQ(s.frames, f.frames - zeros - 1);
    // The first frame kept is the first captured one: its root position is the file's.
    std::vector<Mat3d> G(s.joints());
    std::vector<Vec3d> P(s.joints());
    s.world_pose(0, G, P);
    EXPECT_NEAR(P[0].x(), f.frame(zeros + 1)[0] * s.metres_per_unit, 1e-12);
  }
}

// Daz and MakeHuman conversions ramp from the rest pose into the first pose over a few frames at
// 20-40 degrees per frame; those frames are dropped, the motion after them is kept whole.
TEST(SourceSkeleton, TrimsTheRampFromTheRestPose) {
  for (const auto& [clip, ramp] : {std::pair{"10_04_start.bvh", 5}, std::pair{"60_01_start.bvh", 3},
                                   std::pair{"49_04_start.bvh", 3}}) {
    SCOPED_TRACE(clip);
    SourceOptions keep;
    keep.keep_rest_frame = true;
    const SourceSkeleton all = load_source(clip, keep);
    const SourceSkeleton s = load_source(clip);
    EXPECT_EQ(s.dropped_transient_frames, ramp);
    EXPECT_EQ(s.frames + ramp + (s.dropped_rest_frame ? 1 : 0), all.frames);
    // What is left turns no joint faster than 900 degrees per second (the ramps turn 1800-4800), and is the
    // tail of the untrimmed motion.
    const int n = s.joints();
    for (int f = 0; f + 1 < std::min(s.frames, 10); ++f) {
      for (int j = 0; j < n; ++j) {
        const Mat3d d = s.local_rotations[f * n + j].transpose() * s.local_rotations[(f + 1) * n + j];
        EXPECT_LT(std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) * s.fps / kDeg, 900.0) << s.names[j];
      }
    }
    EXPECT_TRUE(s.local_rotations[0].isApprox(all.local_rotations[(all.frames - s.frames) * n], 1e-12));
  }
  // A clip that is fast throughout keeps its start (four times its median speed is the bar).
  SourceOptions options;
  options.transient_deg_per_s = 1.0;
  EXPECT_EQ(load_source("131_01.bvh", options).dropped_transient_frames, 0);
}

TEST(Flavour, DetectedFromNames) {
  EXPECT_EQ(detect_flavour(load_source("01_01.bvh")), SkeletonFlavour::kCmuMotionBuilderV1);
  EXPECT_EQ(detect_flavour(load_source("02_01.bvh")), SkeletonFlavour::kCmuMotionBuilderV2);
  EXPECT_EQ(detect_flavour(load_source("131_01.bvh")), SkeletonFlavour::kCmu3dsMax);
  EXPECT_EQ(detect_flavour(load_source("11_01.amc")), SkeletonFlavour::kCmuAsf);
  // The other flavours of the CMU corpus (tests/data/motion/corpus/README.md).
  EXPECT_EQ(detect_flavour(load_source("10_04_start.bvh")), SkeletonFlavour::kDaz);
  EXPECT_EQ(detect_flavour(load_source("60_01_start.bvh")), SkeletonFlavour::kDaz);
  EXPECT_EQ(detect_flavour(load_source("49_04_start.bvh")), SkeletonFlavour::kMakeHuman);
  EXPECT_EQ(detect_flavour(load_source("102_01_start.bvh")), SkeletonFlavour::kCmuMotionBuilderLowercase);
  EXPECT_EQ(detect_flavour(load_source("16_01_start.bvh")), SkeletonFlavour::kCmuAsfBvh);
  // Daz has no toe joint: the foot's End Site stands for it; MakeHuman's middle toe does.
  const SourceSkeleton daz = load_source("10_04_start.bvh");
  const auto daz_map = map_joints(daz, SkeletonFlavour::kDaz);
  EXPECT_EQ(daz_map[body::index(body::Joint::kLeftFoot)], daz.joints() + daz.find("lFoot"));
  EXPECT_EQ(daz_map[body::index(body::Joint::kSpine2)], -1);
  EXPECT_EQ(daz.names[daz_map[body::index(body::Joint::kLeftHip)]], "lThigh");
  const SourceSkeleton makehuman = load_source("49_04_start.bvh");
  EXPECT_EQ(makehuman.names[map_joints(makehuman, SkeletonFlavour::kMakeHuman)[body::index(body::Joint::kRightFoot)]],
            "toe3-1.r");
  // In 3ds Max files LeftShoulder is the upper arm, in MotionBuilder files the collar.
  const SourceSkeleton max = load_source("131_01.bvh");
  const auto max_map = map_joints(max, SkeletonFlavour::kCmu3dsMax);
  EXPECT_EQ(max.names[max_map[body::index(body::Joint::kLeftShoulder)]], "LeftShoulder");
  const SourceSkeleton mb = load_source("02_01.bvh");
  const auto mb_map = map_joints(mb, SkeletonFlavour::kCmuMotionBuilderV2);
  EXPECT_EQ(mb.names[mb_map[body::index(body::Joint::kLeftCollar)]], "LeftShoulder");
}

TEST(Flavour, UnknownSkeletonNamesItsJointsAndTheMappingsTried) {
  SourceOptions options;
  options.unit = LengthUnit::kCentimetres;
  const SourceSkeleton s = source_from_bvh(io::read_bvh(kData + "tiny.bvh"), options);
  try {
    detect_flavour(s);
    FAIL();
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(e.kind(), ErrorKind::kMissing);
    EXPECT_NE(m.find("tiny.bvh"), std::string::npos) << m;
    EXPECT_NE(m.find("Chest"), std::string::npos) << m;
    EXPECT_NE(m.find("Leg"), std::string::npos) << m;
    EXPECT_NE(m.find("cmu-motionbuilder-v1"), std::string::npos) << m;
    EXPECT_NE(m.find("cmu-asf"), std::string::npos) << m;
    EXPECT_NE(m.find("smpl"), std::string::npos) << m;
  }
}

struct Posed {
  std::vector<Mat3f> global;
  std::vector<Vec3f> joints;  // frames * 24
};

Posed pose_all(const Motion& m, const body::BodyModel& body) {
  Posed p;
  p.global.resize(m.local_rotations.size());
  p.joints.resize(m.local_rotations.size());
  for (int f = 0; f < m.frames(); ++f) {
    body::forward_kinematics(body, std::span(m.frame_rotations(f), body::kNumJoints), m.root_positions[f],
                             std::span(p.global.data() + f * body::kNumJoints, body::kNumJoints),
                             std::span(p.joints.data() + f * body::kNumJoints, body::kNumJoints));
  }
  return p;
}

// Each limb bone of the retargeted body points within 10 degrees of its source bone, every frame.
class RetargetClip : public ::testing::TestWithParam<const char*> {};

TEST_P(RetargetClip, LimbBonesFollowTheSourceBones) {
  const body::BodyModel body = body::BodyModel::default_body();
  const SourceSkeleton source = load_source(GetParam());
  const Motion m = retarget(source, body);
  ASSERT_EQ(m.frames(), source.frames);
  const auto map = map_joints(source, detect_flavour(source));
  const Posed posed = pose_all(m, body);
  using body::Joint;
  const std::pair<Joint, Joint> bones[] = {
      {Joint::kLeftShoulder, Joint::kLeftElbow}, {Joint::kRightShoulder, Joint::kRightElbow},  // upper arms
      {Joint::kLeftElbow, Joint::kLeftWrist},    {Joint::kRightElbow, Joint::kRightWrist},     // forearms
      {Joint::kLeftHip, Joint::kLeftKnee},       {Joint::kRightHip, Joint::kRightKnee},        // thighs
      {Joint::kLeftKnee, Joint::kLeftAnkle},     {Joint::kRightKnee, Joint::kRightAnkle},      // shins
      {Joint::kSpine1, Joint::kSpine2},          {Joint::kSpine2, Joint::kSpine3},             // spine
      {Joint::kSpine3, Joint::kNeck},            {Joint::kNeck, Joint::kHead},                 // neck
      {Joint::kSpine1, Joint::kSpine3}};
  std::vector<Mat3d> G(source.joints());
  std::vector<Vec3d> P(source.joints());
  double worst_deg = 0;
  for (int f = 0; f < m.frames(); ++f) {
    source.world_pose(f, G, P);
    const Vec3f* J = posed.joints.data() + f * body::kNumJoints;
    for (auto [a, b] : bones) {
      // A joint the source has no counterpart of (Daz's single abdomen for spine1 and spine2) or
      // that stands on an End Site has no source bone to compare with.
      const int sa = map[body::index(a)], sb = map[body::index(b)];
      if (sa < 0 || sb < 0 || sa >= source.joints() || sb >= source.joints()) continue;
      const Vec3d body_dir = (J[body::index(b)] - J[body::index(a)]).cast<double>().normalized();
      const Vec3d src_dir = (P[map[body::index(b)]] - P[map[body::index(a)]]).normalized();
      worst_deg = std::max(worst_deg, std::acos(std::clamp(body_dir.dot(src_dir), -1.0, 1.0)) / kDeg);
    }
  }
  EXPECT_LT(worst_deg, 10.0);
  // Local rotations are rotations.
  for (const Mat3f& R : m.local_rotations) ASSERT_TRUE(math::is_rotation(R, 1e-4f));
}

INSTANTIATE_TEST_SUITE_P(Cmu, RetargetClip,
                         ::testing::Values("01_01.bvh", "02_01.bvh", "05_06.bvh", "131_01.bvh", "131_02.bvh",
                                           "131_03.bvh", "01_01.amc", "11_01.amc", "10_04_start.bvh",
                                           "60_01_start.bvh", "49_04_start.bvh", "102_01_start.bvh",
                                           "16_01_start.bvh", "07_12_start.bvh", "09_10_start.bvh"),
                         [](const auto& info) {
                           std::string n = info.param;
                           std::replace(n.begin(), n.end(), '.', '_');
                           return n;
                         });

TEST(Retarget, WalkKeepsTheLowestFootOnTheFloor) {
  // Floor = 5th percentile of the per-frame lowest sole height: robust to the few frames where a
  // sole dips below the rest. Root scaling by the leg-length ratio is what keeps the body's lowest
  // sole where the source's is.
  //
  // The source's own floor is not level. Measured (source FK, metres): a planted toe stays at one
  // height while planted, but that height climbs from step to step with the walk's forward
  // position z: 1.2-1.9 cm at z = -1.93, 2.4-2.9 at -1.28, 3.3-4.5 at -0.59, 5.0-5.6 at 0.10,
  // 5.5-6.2 at 0.81, 6.7-7.4 at 1.49, i.e. the capture floor rises ~1.6 cm per metre walked
  // (~0.9 degrees). Against the 5th-percentile floors (source 2.4 cm, body 3.1 cm) the source's
  // lowest sole ends the take 5.0-5.7 cm up (frames 336-342 as the left foot starts a step, and
  // frame 289 at 5.0 cm), the body's 5.2 cm (8.3 cm above y = 0): the body follows the source,
  // whose lowest sole is within -0.4..+1.4 cm of the body's on every frame, and the root height
  // ratio body pelvis / source hips is the leg-length ratio 0.936 on every frame. So:
  //  1. every frame: the body's lowest sole is within 5 cm of the source's lowest sole;
  //  2. every frame where the source's lowest sole is within 5 cm of the source's floor (all but
  //     the 8 above): the body's lowest sole is within 5 cm of the body's floor. The others are
  //     counted, listed and bounded, not skipped.
  const body::BodyModel body = body::BodyModel::default_body();
  const SourceSkeleton source = load_source("02_01.bvh");
  const Motion m = retarget(source, body);
  ASSERT_EQ(m.frames(), source.frames);
  const Posed posed = pose_all(m, body);
  const auto map = map_joints(source, detect_flavour(source));
  using body::Joint;
  const int la = body::index(Joint::kLeftAnkle), ra = body::index(Joint::kRightAnkle);
  const int lf = body::index(Joint::kLeftFoot), rf = body::index(Joint::kRightFoot);
  // A foot's sole height: the lower of its toe joint and its ankle joint minus the ankle's rest
  // height above the toe joint (joints sit inside the foot, so the raw minimum would swing by that
  // ~5 cm between heel strike and toe-off even with a foot planted). The same measure for the
  // source, with the source's rest offsets (2.4 / 2.6 cm; the body's are 5.6 / 4.8 cm).
  const auto& rest = body.rest_joints();
  const double body_left_above = rest[la].y() - rest[lf].y(), body_right_above = rest[ra].y() - rest[rf].y();
  std::vector<Vec3d> source_rest(source.joints());
  source.rest_positions(source_rest);
  const double source_left_above = source_rest[map[la]].y() - source_rest[map[lf]].y();
  const double source_right_above = source_rest[map[ra]].y() - source_rest[map[rf]].y();
  const int n = m.frames();
  std::vector<double> body_sole(n), source_sole(n);
  std::vector<Mat3d> G(source.joints());
  std::vector<Vec3d> P(source.joints());
  for (int f = 0; f < n; ++f) {
    const Vec3f* J = posed.joints.data() + f * body::kNumJoints;
    body_sole[f] = std::min({J[la].y() - body_left_above, J[ra].y() - body_right_above, double(J[lf].y()),
                             double(J[rf].y())});
    source.world_pose(f, G, P);
    source_sole[f] = std::min({P[map[la]].y() - source_left_above, P[map[ra]].y() - source_right_above,
                               P[map[lf]].y(), P[map[rf]].y()});
  }
  auto floor_of = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 20];
  };
  const double body_floor = floor_of(body_sole), source_floor = floor_of(source_sole);
  // 1. The body's lowest sole follows the source's, every frame.
  double worst_vs_source = 0;
  int worst_vs_source_frame = -1;
  for (int f = 0; f < n; ++f) {
    const double d = std::abs(body_sole[f] - source_sole[f]);
    if (d > worst_vs_source) worst_vs_source = d, worst_vs_source_frame = f;
  }
  EXPECT_LT(worst_vs_source, 0.05) << "frame " << worst_vs_source_frame;
  // 2. On the floor wherever the source is.
  double worst = 0;
  int worst_frame = -1, off_floor = 0;
  std::string off_floor_frames;
  for (int f = 0; f < n; ++f) {
    if (std::abs(source_sole[f] - source_floor) >= 0.05) {
      ++off_floor;
      off_floor_frames += ' ';
      off_floor_frames += std::to_string(f);
      continue;
    }
    const double d = std::abs(body_sole[f] - body_floor);
    if (d > worst) worst = d, worst_frame = f;
  }
  EXPECT_LT(worst, 0.05) << "frame " << worst_frame;
  EXPECT_LE(off_floor, 10) << "frames where the source's lowest sole is 5 cm or more off its floor:" << off_floor_frames;
  // And the floor is where a standing body's feet are: near y = 0 in the source's world.
  EXPECT_LT(std::abs(body_floor), 0.10);
  // 3. Every frame, against the floor as it is: a line y = a + c s along the walk (s = the root's
  //    ground position along the walk's direction, first to last frame), fitted by least squares
  //    through the planted frames (the lowest third of the body's sole heights).
  const Vec3f& first_root = posed.joints[0];
  const Vec3f& last_root = posed.joints[static_cast<std::size_t>(n - 1) * body::kNumJoints];
  Eigen::Vector2d walk(last_root.x() - first_root.x(), last_root.z() - first_root.z());
  ASSERT_GT(walk.norm(), 1.0);  // 02_01 walks about 3.5 m
  walk.normalize();
  auto along = [&](int f) {
    const Vec3f& root = posed.joints[static_cast<std::size_t>(f) * body::kNumJoints];
    return walk.dot(Eigen::Vector2d(root.x() - first_root.x(), root.z() - first_root.z()));
  };
  std::vector<double> sorted_sole = body_sole;
  std::sort(sorted_sole.begin(), sorted_sole.end());
  const double planted_below = sorted_sole[sorted_sole.size() / 3];
  double s0 = 0, s1 = 0, s2 = 0, y0 = 0, y1 = 0;
  for (int f = 0; f < n; ++f) {
    if (body_sole[f] > planted_below) continue;
    const double x = along(f);
    s0 += 1, s1 += x, s2 += x * x, y0 += body_sole[f], y1 += x * body_sole[f];
  }
  const double slope = (s0 * y1 - s1 * y0) / (s0 * s2 - s1 * s1);
  const double offset = (y0 - slope * s1) / s0;
  const double tilt_deg = std::atan(slope) * 180.0 / std::numbers::pi;
  EXPECT_LT(std::abs(tilt_deg), 3.0);  // a floor, not a slope: the capture floor tilts ~0.9 degrees
  double worst_plane = 0;
  int worst_plane_frame = -1;
  for (int f = 0; f < n; ++f) {
    const double d = std::abs(body_sole[f] - (offset + slope * along(f)));
    if (d > worst_plane) worst_plane = d, worst_plane_frame = f;
  }
  EXPECT_LT(worst_plane, 0.05) << "frame " << worst_plane_frame << ", floor tilt " << tilt_deg << " deg";
  std::printf("02_01: lowest sole vs the fitted floor (tilt %.2f deg): worst %.2f cm at frame %d of %d\n",
              tilt_deg, 100 * worst_plane, worst_plane_frame, n);
}

TEST(Retarget, RootScaledByLegLengthRatio) {
  const body::BodyModel body = body::BodyModel::default_body();
  const SourceSkeleton source = load_source("131_01.bvh");
  RetargetReport report;
  const Motion m = retarget(source, body, {}, &report);
  EXPECT_NEAR(report.root_scale, report.body_leg_length_m / report.source_leg_length_m, 1e-12);
  EXPECT_GT(report.source_leg_length_m, 0.6);
  EXPECT_LT(report.source_leg_length_m, 1.1);
  std::vector<Mat3d> G(source.joints());
  std::vector<Vec3d> P(source.joints());
  source.world_pose(100, G, P);
  EXPECT_TRUE(m.root_positions[100].cast<double>().isApprox(P[0] * report.root_scale, 1e-5));
}

}  // namespace
}  // namespace robustcap::motion
