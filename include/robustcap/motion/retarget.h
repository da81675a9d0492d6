#pragma once
// Retargeting a source skeleton's motion onto the 24-joint body.
//
// Per frame, each body joint with a mapped source joint gets the global rotation that (1) carries
// the rest-pose alignment between the body's bone and the source's bone (so differently posed rest
// skeletons, e.g. arms-down vs T-pose, agree) and the source joint's twist, and (2) is then
// corrected by the shortest arc so that the body bone points exactly along the source bone in the
// world. Local rotations follow by rotation IK (spec §1.5). Unmapped joints keep their parent's
// orientation. The root position is the source root scaled by the ratio of leg lengths (hip to
// knee to ankle), so a body with shorter legs keeps its feet on the floor.
#include <array>
#include <cstdint>
#include <string_view>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/motion/motion.h"
#include "robustcap/motion/source_skeleton.h"

namespace robustcap::motion {

enum class SkeletonFlavour : std::uint8_t {
  kCmuMotionBuilderV1,         // CMU's MotionBuilder conversions (Hips, LeftUpLeg, ..., LFingers)
  kCmuMotionBuilderV2,         // the same with LeftHandIndex1 fingers
  kCmuMotionBuilderLowercase,  // lower-case MotionBuilder names (hip, lhip, lknee, lefttoebase, ...)
  kCmu3dsMax,                  // 3ds Max conversions (LeftHip, LeftKnee, Chest2, LeftCollar, ...)
  kCmuAsf,                     // Acclaim bone names from ASF/AMC (root, lfemur, ltibia, lhumerus, ...)
  kCmuAsfBvh,                  // Acclaim bone names in a BVH conversion (hip, lfemur, ..., upperneck as the neck)
  kDaz,                        // Daz/Poser (hip, abdomen, chest, lCollar, lShldr, lThigh, lShin, ...)
  kMakeHuman,                  // MakeHuman-style with face and finger joints (lbuttock, lhip, toe3-1.l, ...)
  kSmpl,                       // SMPL joint names (what robustcap's BVH writer produces)
};
std::string_view to_string(SkeletonFlavour flavour) noexcept;  // "cmu-motionbuilder-v1", ...

// One named table per flavour: the source joint for each body joint ("" = unmapped) and extra
// names that must be present to tell the flavour apart (v1 and v2 differ only in finger names).
// Names are matched case-insensitively. An entry may list alternatives ("root|hip": the first one
// present is used) and may name a joint's end site ("lFoot+end": where the joint's End Site sits,
// for skeletons without a toe joint).
struct FlavourMapping {
  SkeletonFlavour flavour;
  std::array<std::string_view, body::kNumJoints> source_joint;
  std::vector<std::string_view> signature;
  std::vector<std::string_view> ignored;  // source joints known to the flavour but not mapped
};
const std::vector<FlavourMapping>& flavour_mappings();
const FlavourMapping& flavour_mapping(SkeletonFlavour flavour);

// The first flavour whose names are all present (case-insensitive). Throws kMissing naming the
// skeleton's unknown joints and, per flavour tried, the names it lacked.
SkeletonFlavour detect_flavour(const SourceSkeleton& source);
// The source point a mapping entry names: the first alternative present, a joint index or, for
// "NAME+end", source.joints() + NAME's index when that joint has an End Site; -1 when none is.
int resolve_source_joint(const SourceSkeleton& source, std::string_view entry);
// Source joint index per body joint (-1 = unmapped). An end-site entry ("lFoot+end") maps to
// source.joints() + the joint's index.
std::array<int, body::kNumJoints> map_joints(const SourceSkeleton& source, SkeletonFlavour flavour);

struct RetargetOptions {
  // Scale the root trajectory by body leg length / source leg length (keeps feet on the floor).
  bool scale_root_by_leg_length = true;
  void validate() const {}
};

struct RetargetReport {
  SkeletonFlavour flavour = SkeletonFlavour::kSmpl;
  double source_leg_length_m = 0;
  double body_leg_length_m = 0;
  double root_scale = 1;
};

// The body's retargeted Motion (fps of the source, Y-up, metres). `report` may be null.
Motion retarget(const SourceSkeleton& source, const body::BodyModel& body, const RetargetOptions& options = {},
                RetargetReport* report = nullptr);

// For every body joint j with a main child c (1->4, 4->7, ...; leaves have none), that child;
// -1 for leaves. The pelvis is aligned by its hip line and spine instead.
int main_child(int joint) noexcept;

}  // namespace robustcap::motion
