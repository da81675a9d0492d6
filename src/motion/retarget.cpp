#include "robustcap/motion/retarget.h"

#include <cmath>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::motion {
namespace {

using body::Joint;
using body::index;

// Builds a table from {body joint, source name} pairs.
std::array<std::string_view, body::kNumJoints> table(std::initializer_list<std::pair<Joint, std::string_view>> rows) {
  std::array<std::string_view, body::kNumJoints> t{};
  for (const auto& [joint, name] : rows) t[index(joint)] = name;
  return t;
}

std::vector<FlavourMapping> make_mappings() {
  std::vector<FlavourMapping> m;
  // CMU MotionBuilder conversions: LeftShoulder = collar, LeftArm = upper arm. Neck1 (mid-neck)
  // stands for SMPL's neck because Neck sits at Spine1's position (zero offset) and would give the
  // upper spine no direction; LFingers/LeftHandIndex1 stand for the hand for the same reason.
  auto motionbuilder = [](std::string_view left_fingers, std::string_view right_fingers) {
    return table({{Joint::kPelvis, "Hips"},         {Joint::kLeftHip, "LeftUpLeg"},     {Joint::kRightHip, "RightUpLeg"},
                  {Joint::kSpine1, "LowerBack"},    {Joint::kLeftKnee, "LeftLeg"},      {Joint::kRightKnee, "RightLeg"},
                  {Joint::kSpine2, "Spine"},        {Joint::kLeftAnkle, "LeftFoot"},    {Joint::kRightAnkle, "RightFoot"},
                  {Joint::kSpine3, "Spine1"},       {Joint::kLeftFoot, "LeftToeBase"},  {Joint::kRightFoot, "RightToeBase"},
                  {Joint::kNeck, "Neck1"},          {Joint::kLeftCollar, "LeftShoulder"}, {Joint::kRightCollar, "RightShoulder"},
                  {Joint::kHead, "Head"},           {Joint::kLeftShoulder, "LeftArm"},  {Joint::kRightShoulder, "RightArm"},
                  {Joint::kLeftElbow, "LeftForeArm"}, {Joint::kRightElbow, "RightForeArm"}, {Joint::kLeftWrist, "LeftHand"},
                  {Joint::kRightWrist, "RightHand"}, {Joint::kLeftHand, left_fingers}, {Joint::kRightHand, right_fingers}});
  };
  m.push_back({SkeletonFlavour::kCmuMotionBuilderV2, motionbuilder("LeftHandIndex1", "RightHandIndex1"),
               {"LeftUpLeg", "LeftArm"},
               {"LHipJoint", "RHipJoint", "Neck", "LeftFingerBase", "RightFingerBase", "LThumb", "RThumb"}});
  m.push_back({SkeletonFlavour::kCmuMotionBuilderV1, motionbuilder("LFingers", "RFingers"),
               {"LeftUpLeg", "LeftArm"},
               {"LHipJoint", "RHipJoint", "Neck", "LeftFingerBase", "RightFingerBase", "LThumb", "RThumb"}});
  // 3ds Max style: LeftCollar = collar, LeftShoulder = upper arm; lowerneck has a zero offset.
  m.push_back({SkeletonFlavour::kCmu3dsMax,
               table({{Joint::kPelvis, "Hips"},        {Joint::kLeftHip, "LeftHip"},       {Joint::kRightHip, "RightHip"},
                      {Joint::kSpine1, "lowerback"},   {Joint::kLeftKnee, "LeftKnee"},     {Joint::kRightKnee, "RightKnee"},
                      {Joint::kSpine2, "Chest"},       {Joint::kLeftAnkle, "LeftAnkle"},   {Joint::kRightAnkle, "RightAnkle"},
                      {Joint::kSpine3, "Chest2"},      {Joint::kLeftFoot, "LeftToe"},      {Joint::kRightFoot, "RightToe"},
                      {Joint::kNeck, "Neck"},          {Joint::kLeftCollar, "LeftCollar"}, {Joint::kRightCollar, "RightCollar"},
                      {Joint::kHead, "Head"},          {Joint::kLeftShoulder, "LeftShoulder"}, {Joint::kRightShoulder, "RightShoulder"},
                      {Joint::kLeftElbow, "LeftElbow"}, {Joint::kRightElbow, "RightElbow"}, {Joint::kLeftWrist, "LeftWrist"},
                      {Joint::kRightWrist, "RightWrist"}, {Joint::kLeftHand, "LFingers"}, {Joint::kRightHand, "RFingers"}}),
               {"LeftCollar", "LeftHip"},
               {"LHipJoint", "RHipJoint", "lowerneck", "lhand", "rhand", "LThumb", "RThumb"}});
  // Acclaim bone names: one joint per bone at the bone's start.
  auto acclaim = [](std::string_view pelvis, std::string_view neck) {
    return table({{Joint::kPelvis, pelvis},      {Joint::kLeftHip, "lfemur"},      {Joint::kRightHip, "rfemur"},
                  {Joint::kSpine1, "lowerback"},  {Joint::kLeftKnee, "ltibia"},     {Joint::kRightKnee, "rtibia"},
                  {Joint::kSpine2, "upperback"},  {Joint::kLeftAnkle, "lfoot"},     {Joint::kRightAnkle, "rfoot"},
                  {Joint::kSpine3, "thorax"},     {Joint::kLeftFoot, "ltoes"},      {Joint::kRightFoot, "rtoes"},
                  {Joint::kNeck, neck},           {Joint::kLeftCollar, "lclavicle"}, {Joint::kRightCollar, "rclavicle"},
                  {Joint::kHead, "head"},         {Joint::kLeftShoulder, "lhumerus"}, {Joint::kRightShoulder, "rhumerus"},
                  {Joint::kLeftElbow, "lradius"}, {Joint::kRightElbow, "rradius"},  {Joint::kLeftWrist, "lwrist"},
                  {Joint::kRightWrist, "rwrist"}, {Joint::kLeftHand, "lhand"},      {Joint::kRightHand, "rhand"}});
  };
  // ASF/AMC as read (the ASF reader names the root "root").
  m.push_back({SkeletonFlavour::kCmuAsf, acclaim("root", "lowerneck"), {"lfemur", "lhumerus"},
               {"lhipjoint", "rhipjoint", "upperneck", "lfingers", "rfingers", "lthumb", "rthumb"}});
  // BVH conversions with Acclaim names (CMU 16_01): the root is "hip", and the conversion puts
  // lowerneck at the thorax joint (a zero-length thorax bone), so upperneck stands for the neck.
  m.push_back({SkeletonFlavour::kCmuAsfBvh, acclaim("hip", "upperneck"), {"lfemur", "lhumerus", "lowerneck"},
               {"lhipjoint", "rhipjoint", "lowerneck", "lfingers", "rfingers", "lthumb", "rthumb"}});
  // Lower-case MotionBuilder names (CMU 102_01): as above, with lhip/lknee/lfoot for the leg,
  // abdomen/chest for the spine and neck1 for the neck (neck sits at the chest's position).
  m.push_back({SkeletonFlavour::kCmuMotionBuilderLowercase,
               table({{Joint::kPelvis, "hip"},          {Joint::kLeftHip, "lhip"},          {Joint::kRightHip, "rhip"},
                      {Joint::kSpine1, "lowerback"},    {Joint::kLeftKnee, "lknee"},        {Joint::kRightKnee, "rknee"},
                      {Joint::kSpine2, "abdomen"},      {Joint::kLeftAnkle, "lfoot"},       {Joint::kRightAnkle, "rfoot"},
                      {Joint::kSpine3, "chest"},        {Joint::kLeftFoot, "lefttoebase"},  {Joint::kRightFoot, "righttoebase"},
                      {Joint::kNeck, "neck1"},          {Joint::kLeftCollar, "lcollar"},    {Joint::kRightCollar, "rcollar"},
                      {Joint::kHead, "head"},           {Joint::kLeftShoulder, "lshoulder"}, {Joint::kRightShoulder, "rshoulder"},
                      {Joint::kLeftElbow, "lelbow"},    {Joint::kRightElbow, "relbow"},     {Joint::kLeftWrist, "lhand"},
                      {Joint::kRightWrist, "rhand"},    {Joint::kLeftHand, "lefthandindex1|leftfingerbase"},
                      {Joint::kRightHand, "righthandindex1|rightfingerbase"}}),
               {"lhipjoint"},
               {"lhipjoint", "rhipjoint", "neck", "leftfingerbase", "rightfingerbase", "lthumb", "rthumb"}});
  // Daz/Poser (CMU subjects 10-14, 60, 61): one abdomen and one chest joint for SMPL's three spine
  // joints (spine2 follows spine1), no toe joint (the foot's End Site stands for it), fingers and
  // eyes ignored. lButtock is a short bone at the hip; the thigh joint is the hip joint.
  m.push_back({SkeletonFlavour::kDaz,
               table({{Joint::kPelvis, "hip"},          {Joint::kLeftHip, "lThigh"},        {Joint::kRightHip, "rThigh"},
                      {Joint::kSpine1, "abdomen"},      {Joint::kLeftKnee, "lShin"},        {Joint::kRightKnee, "rShin"},
                      {Joint::kLeftAnkle, "lFoot"},     {Joint::kRightAnkle, "rFoot"},
                      {Joint::kSpine3, "chest"},        {Joint::kLeftFoot, "lToe|lFoot+end"}, {Joint::kRightFoot, "rToe|rFoot+end"},
                      {Joint::kNeck, "neck"},           {Joint::kLeftCollar, "lCollar"},    {Joint::kRightCollar, "rCollar"},
                      {Joint::kHead, "head"},           {Joint::kLeftShoulder, "lShldr"},   {Joint::kRightShoulder, "rShldr"},
                      {Joint::kLeftElbow, "lForeArm"},  {Joint::kRightElbow, "rForeArm"},   {Joint::kLeftWrist, "lHand"},
                      {Joint::kRightWrist, "rHand"},    {Joint::kLeftHand, "lMid1|lHand+end"},
                      {Joint::kRightHand, "rMid1|rHand+end"}}),
               {"lButtock"},
               {"lButtock", "rButtock", "leftEye", "rightEye", "lThumb1", "lThumb2", "lIndex1", "lIndex2", "lMid2",
                "lRing1", "lRing2", "lPinky1", "lPinky2", "rThumb1", "rThumb2", "rIndex1", "rIndex2", "rMid2", "rRing1",
                "rRing2", "rPinky1", "rPinky2"}});
  // MakeHuman-style rigs (CMU 49_04: 165 joints with face, tongue, finger and toe joints): the body
  // chain is Daz-like in lower case; the middle toe and middle finger stand for SMPL's foot and hand.
  m.push_back({SkeletonFlavour::kMakeHuman,
               table({{Joint::kPelvis, "hip"},          {Joint::kLeftHip, "lhip"},          {Joint::kRightHip, "rhip"},
                      {Joint::kSpine1, "abdomen"},      {Joint::kLeftKnee, "lknee"},        {Joint::kRightKnee, "rknee"},
                      {Joint::kLeftAnkle, "lfoot"},     {Joint::kRightAnkle, "rfoot"},
                      {Joint::kSpine3, "chest"},        {Joint::kLeftFoot, "toe3-1.l|lfoot+end"},
                      {Joint::kRightFoot, "toe3-1.r|rfoot+end"},
                      {Joint::kNeck, "neck"},           {Joint::kLeftCollar, "lcollar"},    {Joint::kRightCollar, "rcollar"},
                      {Joint::kHead, "head"},           {Joint::kLeftShoulder, "lshoulder"}, {Joint::kRightShoulder, "rshoulder"},
                      {Joint::kLeftElbow, "lelbow"},    {Joint::kRightElbow, "relbow"},     {Joint::kLeftWrist, "lhand"},
                      {Joint::kRightWrist, "rhand"},    {Joint::kLeftHand, "finger3-1.l|lhand+end"},
                      {Joint::kRightHand, "finger3-1.r|rhand+end"}}),
               {"lbuttock"},
               {"lbuttock", "rbuttock", "neck1"}});
  // SMPL-named skeletons (what robustcap's BVH writer produces).
  std::array<std::string_view, body::kNumJoints> smpl{};
  for (int j = 0; j < body::kNumJoints; ++j) smpl[j] = body::joint_name(j);
  m.push_back({SkeletonFlavour::kSmpl, smpl, {}, {}});
  return m;
}

// Shortest-arc rotation taking unit vector a to unit vector b.
Mat3d shortest_arc(const Vec3d& a, const Vec3d& b) {
  const Vec3d axis = a.cross(b);
  const double s = axis.norm();
  const double c = a.dot(b);
  if (s < 1e-12) {
    if (c > 0) return Mat3d::Identity();
    // Opposite: half-turn about any axis perpendicular to a.
    Vec3d perp = a.cross(Vec3d::UnitX());
    if (perp.norm() < 1e-6) perp = a.cross(Vec3d::UnitY());
    return math::axis_angle_to_matrix(Vec3d(perp.normalized() * M_PI));
  }
  return math::axis_angle_to_matrix(Vec3d(axis / s * std::atan2(s, c)));
}

// Orthonormal frame (columns: lateral, up, forward) from a lateral and a rough up vector.
Mat3d triad(const Vec3d& lateral, const Vec3d& up) {
  const Vec3d x = lateral.normalized();
  const Vec3d z = x.cross(up).normalized();
  const Vec3d y = z.cross(x);
  Mat3d m;
  m.col(0) = x;
  m.col(1) = y;
  m.col(2) = z;
  return m;
}

constexpr double kMinBoneM = 1e-6;

// The first mapped joint along j's chain of main children (spine1 -> spine2 -> spine3): a source
// with fewer spine joints than the body leaves spine2 unmapped, and spine1's bone then points at
// spine3. -1 when the chain has none.
int mapped_main_descendant(int j, const std::array<int, body::kNumJoints>& src) {
  for (int c = main_child(j); c >= 0; c = main_child(c)) {
    if (src[c] >= 0) return c;
  }
  return -1;
}

template <typename P>
double leg_length(const P& p, int hip, int knee, int ankle) {
  return (p(knee) - p(hip)).norm() + (p(ankle) - p(knee)).norm();
}

}  // namespace

std::string_view to_string(SkeletonFlavour flavour) noexcept {
  switch (flavour) {
    case SkeletonFlavour::kCmuMotionBuilderV1: return "cmu-motionbuilder-v1";
    case SkeletonFlavour::kCmuMotionBuilderV2: return "cmu-motionbuilder-v2";
    case SkeletonFlavour::kCmu3dsMax: return "cmu-3dsmax";
    case SkeletonFlavour::kCmuMotionBuilderLowercase: return "cmu-motionbuilder-lowercase";
    case SkeletonFlavour::kCmuAsf: return "cmu-asf";
    case SkeletonFlavour::kCmuAsfBvh: return "cmu-asf-bvh";
    case SkeletonFlavour::kDaz: return "daz";
    case SkeletonFlavour::kMakeHuman: return "makehuman";
    case SkeletonFlavour::kSmpl: return "smpl";
  }
  return "?";
}

const std::vector<FlavourMapping>& flavour_mappings() {
  static const std::vector<FlavourMapping> mappings = make_mappings();
  return mappings;
}

const FlavourMapping& flavour_mapping(SkeletonFlavour flavour) {
  for (const FlavourMapping& m : flavour_mappings()) {
    if (m.flavour == flavour) return m;
  }
  throw Error(ErrorKind::kUnsupported, "no mapping table for flavour " + std::string(to_string(flavour)));
}

int main_child(int joint) noexcept {
  static constexpr std::array<int, body::kNumJoints> kMainChild = {
      -1, 4, 5, 6, 7, 8, 9, 10, 11, 12, -1, -1, 15, 16, 17, -1, 18, 19, 20, 21, 22, 23, -1, -1};
  return kMainChild[joint];
}

SkeletonFlavour detect_flavour(const SourceSkeleton& source) {
  std::string tried;
  for (const FlavourMapping& m : flavour_mappings()) {
    std::string missing;
    auto require = [&](std::string_view entry) {
      if (!entry.empty() && resolve_source_joint(source, entry) < 0)
        missing += (missing.empty() ? "" : ", ") + std::string(entry);
    };
    for (auto entry : m.source_joint) require(entry);
    for (auto entry : m.signature) require(entry);
    if (missing.empty()) return m.flavour;
    tried += "; " + std::string(to_string(m.flavour)) + " lacks " + missing;
  }
  std::string unknown;
  for (int k = 0; k < source.joints(); ++k) {
    bool known = false;
    for (const FlavourMapping& m : flavour_mappings()) {
      for (auto entry : m.source_joint) known = known || (!entry.empty() && resolve_source_joint(source, entry) == k);
      for (auto name : m.ignored) known = known || source.find(name) == k;
    }
    if (!known) unknown += (unknown.empty() ? "" : ", ") + source.names[k];
  }
  throw Error(ErrorKind::kMissing, source.source + ": unknown skeleton: joints no mapping knows: " +
                                       (unknown.empty() ? std::string("(none)") : unknown) + "; mappings tried" + tried);
}

int resolve_source_joint(const SourceSkeleton& source, std::string_view entry) {
  while (!entry.empty()) {
    const auto bar = entry.find('|');
    std::string_view name = entry.substr(0, bar);
    constexpr std::string_view kEnd = "+end";
    int found = -1;
    if (name.size() > kEnd.size() && name.substr(name.size() - kEnd.size()) == kEnd) {
      const int joint = source.find(name.substr(0, name.size() - kEnd.size()));
      if (joint >= 0 && source.end_sites[joint].norm() > 0) found = source.joints() + joint;
    } else {
      found = source.find(name);
    }
    if (found >= 0) return found;
    if (bar == std::string_view::npos) break;
    entry = entry.substr(bar + 1);
  }
  return -1;
}

std::array<int, body::kNumJoints> map_joints(const SourceSkeleton& source, SkeletonFlavour flavour) {
  const FlavourMapping& m = flavour_mapping(flavour);
  std::array<int, body::kNumJoints> out{};
  for (int j = 0; j < body::kNumJoints; ++j)
    out[j] = m.source_joint[j].empty() ? -1 : resolve_source_joint(source, m.source_joint[j]);
  return out;
}

Motion retarget(const SourceSkeleton& source, const body::BodyModel& body, const RetargetOptions& options,
                RetargetReport* report) {
  options.validate();
  const SkeletonFlavour flavour = detect_flavour(source);
  const std::array<int, body::kNumJoints> src = map_joints(source, flavour);
  for (int j : {index(Joint::kPelvis), index(Joint::kLeftHip), index(Joint::kRightHip), index(Joint::kLeftKnee),
                index(Joint::kRightKnee), index(Joint::kLeftAnkle), index(Joint::kRightAnkle), index(Joint::kSpine3)}) {
    if (src[j] < 0) {
      throw Error(ErrorKind::kMissing, source.source + ": flavour " + std::string(to_string(flavour)) +
                                           " maps no source joint to " + std::string(body::joint_name(j)));
    }
  }
  // Source points: the joints, then one end site per joint (index n_src + joint), which stands in
  // for a missing toe or finger joint; an end site turns with its joint.
  const int n_src = source.joints();
  std::vector<Vec3d> rest(2 * static_cast<std::size_t>(n_src));
  source.rest_positions(std::span(rest.data(), static_cast<std::size_t>(n_src)));
  for (int k = 0; k < n_src; ++k) rest[n_src + k] = rest[k] + source.end_sites[k] * source.metres_per_unit;

  std::array<Vec3d, body::kNumJoints> body_rest;
  for (int j = 0; j < body::kNumJoints; ++j) body_rest[j] = body.rest_joints()[j].cast<double>();

  // Rest alignment per body joint: A_j takes the body's rest bone onto the source's rest bone, so
  // G_j = G_source * A_j reproduces the source's rest-to-pose change on the body.
  enum class Kind { kUnmapped, kBone, kTwistOnly, kRoot };
  std::array<Kind, body::kNumJoints> kind{};
  std::array<Mat3d, body::kNumJoints> align;
  std::array<Vec3d, body::kNumJoints> body_bone_dir;
  std::array<int, body::kNumJoints> bone_end;  // the body joint the bone of a kBone joint points at
  bone_end.fill(-1);
  const auto lhip = index(Joint::kLeftHip), rhip = index(Joint::kRightHip), spine3 = index(Joint::kSpine3);
  align[0] = triad(rest[src[lhip]] - rest[src[rhip]], rest[src[spine3]] - rest[src[0]]) *
             triad(body_rest[lhip] - body_rest[rhip], body_rest[spine3] - body_rest[0]).transpose();
  kind[0] = Kind::kRoot;
  for (int j = 1; j < body::kNumJoints; ++j) {
    align[j] = align[body::kParents[j]];
    if (src[j] < 0) {
      kind[j] = Kind::kUnmapped;
      continue;
    }
    const int c = mapped_main_descendant(j, src);
    kind[j] = Kind::kTwistOnly;
    if (c >= 0) {
      bone_end[j] = c;
      const Vec3d source_bone = rest[src[c]] - rest[src[j]];
      const Vec3d body_bone = body_rest[c] - body_rest[j];
      if (source_bone.norm() > kMinBoneM && body_bone.norm() > kMinBoneM) {
        kind[j] = Kind::kBone;
        body_bone_dir[j] = body_bone.normalized();
        // The twist about the bone comes from the parent's alignment; the swing from the rest
        // bones, so arms-down and T-pose rest skeletons agree.
        const Mat3d parent_align = align[body::kParents[j]];
        align[j] = shortest_arc((parent_align * body_bone_dir[j]).normalized(), source_bone.normalized()) * parent_align;
      }
    }
  }

  auto src_rest = [&](int j) { return rest[src[j]]; };
  auto body_rest_at = [&](int j) { return body_rest[j]; };
  const double source_leg = 0.5 * (leg_length(src_rest, lhip, index(Joint::kLeftKnee), index(Joint::kLeftAnkle)) +
                                   leg_length(src_rest, rhip, index(Joint::kRightKnee), index(Joint::kRightAnkle)));
  const double body_leg = 0.5 * (leg_length(body_rest_at, lhip, index(Joint::kLeftKnee), index(Joint::kLeftAnkle)) +
                                 leg_length(body_rest_at, rhip, index(Joint::kRightKnee), index(Joint::kRightAnkle)));
  if (!(source_leg > kMinBoneM)) {
    throw Error(ErrorKind::kValue, source.source + ": the source legs have zero length in the rest pose");
  }
  const double root_scale = options.scale_root_by_leg_length ? body_leg / source_leg : 1.0;
  if (report) *report = {flavour, source_leg, body_leg, root_scale};

  Motion motion;
  motion.fps = source.fps;
  motion.source = source.source;
  motion.resize(source.frames);
  std::vector<Mat3d> G_src(2 * static_cast<std::size_t>(n_src));
  std::vector<Vec3d> P_src(2 * static_cast<std::size_t>(n_src));
  std::array<Mat3d, body::kNumJoints> G;
  std::array<Mat3f, body::kNumJoints> G_f, L_f;
  for (int f = 0; f < source.frames; ++f) {
    source.world_pose(f, std::span(G_src.data(), static_cast<std::size_t>(n_src)),
                      std::span(P_src.data(), static_cast<std::size_t>(n_src)));
    for (int k = 0; k < n_src; ++k) {
      G_src[n_src + k] = G_src[k];
      P_src[n_src + k] = P_src[k] + G_src[k] * (source.end_sites[k] * source.metres_per_unit);
    }
    for (int j = 0; j < body::kNumJoints; ++j) {
      switch (kind[j]) {
        case Kind::kRoot:
          G[j] = G_src[src[j]] * align[j];
          break;
        case Kind::kUnmapped:
          G[j] = G[body::kParents[j]];
          break;
        case Kind::kTwistOnly:
          G[j] = G_src[src[j]] * align[j];
          break;
        case Kind::kBone: {
          const Mat3d guess = G_src[src[j]] * align[j];
          const Vec3d target = P_src[src[bone_end[j]]] - P_src[src[j]];
          G[j] = target.norm() > kMinBoneM ? Mat3d(shortest_arc((guess * body_bone_dir[j]).normalized(),
                                                                target.normalized()) * guess)
                                           : guess;
          break;
        }
      }
    }
    for (int j = 0; j < body::kNumJoints; ++j) G_f[j] = math::orthonormalize(G[j]).cast<float>();
    body::inverse_kinematics_rotations(G_f, L_f);
    Mat3f* out = motion.frame_rotations(f);
    for (int j = 0; j < body::kNumJoints; ++j) out[j] = L_f[j];
    motion.root_positions[f] = (P_src[src[0]] * root_scale).cast<float>();
  }
  return motion;
}

}  // namespace robustcap::motion
