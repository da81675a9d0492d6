// Names of the joints, IMUs and landmarks (spec §1.2, §1.7, §1.8).
#include "robustcap/body/skeleton.h"

namespace robustcap::body {

namespace {

constexpr std::array<std::string_view, kNumJoints> kJointNames = {
    "pelvis",      "left_hip",       "right_hip",      "spine1",     "left_knee",   "right_knee",
    "spine2",      "left_ankle",     "right_ankle",    "spine3",     "left_foot",   "right_foot",
    "neck",        "left_collar",    "right_collar",   "head",       "left_shoulder", "right_shoulder",
    "left_elbow",  "right_elbow",    "left_wrist",     "right_wrist", "left_hand",  "right_hand"};

constexpr std::array<std::string_view, kNumImus> kImuNames = {
    "left_forearm", "right_forearm", "left_lower_leg", "right_lower_leg", "head", "pelvis"};

constexpr std::array<std::string_view, kNumLandmarks> kLandmarkNames = {
    "nose",           "left_eye_inner", "left_eye",        "left_eye_outer", "right_eye_inner",
    "right_eye",      "right_eye_outer", "left_ear",       "right_ear",      "mouth_left",
    "mouth_right",    "left_shoulder",  "right_shoulder",  "left_elbow",     "right_elbow",
    "left_wrist",     "right_wrist",    "left_pinky",      "right_pinky",    "left_index",
    "right_index",    "left_thumb",     "right_thumb",     "left_hip",       "right_hip",
    "left_knee",      "right_knee",     "left_ankle",      "right_ankle",    "left_heel",
    "right_heel",     "left_foot_index", "right_foot_index"};

// The tree must be topologically ordered for the single-pass FK of kinematics.cpp.
constexpr bool parents_precede_children() {
  if (kParents[0] != -1) return false;
  for (int i = 1; i < kNumJoints; ++i) {
    if (kParents[i] < 0 || kParents[i] >= i) return false;
  }
  return true;
}
static_assert(parents_precede_children());

}  // namespace

std::string_view joint_name(int joint) noexcept {
  return joint >= 0 && joint < kNumJoints ? kJointNames[joint] : std::string_view("unknown");
}

std::string_view imu_name(int imu) noexcept {
  return imu >= 0 && imu < kNumImus ? kImuNames[imu] : std::string_view("unknown");
}

std::string_view landmark_name(int landmark) noexcept {
  return landmark >= 0 && landmark < kNumLandmarks ? kLandmarkNames[landmark] : std::string_view("unknown");
}

}  // namespace robustcap::body
