#pragma once
// The 24 SMPL joints, their tree (spec §1.2), the 6 IMUs (spec §1.7) and the 33 MediaPipe Pose
// landmarks with their SMPL counterparts (spec §1.8).
#include <array>
#include <cstdint>
#include <string_view>

namespace robustcap::body {

inline constexpr int kNumJoints = 24;
inline constexpr int kNumImus = 6;
inline constexpr int kNumLandmarks = 33;
inline constexpr int kNumSmplVertices = 6890;

enum class Joint : std::uint8_t {
  kPelvis, kLeftHip, kRightHip, kSpine1, kLeftKnee, kRightKnee, kSpine2, kLeftAnkle, kRightAnkle,
  kSpine3, kLeftFoot, kRightFoot, kNeck, kLeftCollar, kRightCollar, kHead, kLeftShoulder,
  kRightShoulder, kLeftElbow, kRightElbow, kLeftWrist, kRightWrist, kLeftHand, kRightHand,
};
constexpr int index(Joint j) noexcept { return static_cast<int>(j); }

// Parent of each joint; -1 for the pelvis. Every parent index is smaller than its child.
inline constexpr std::array<int, kNumJoints> kParents = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8,
                                                         9,  9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21};
// "pelvis", "left_hip", ... (SMPL's names).
std::string_view joint_name(int joint) noexcept;

// IMU order used everywhere; the root IMU is last.
enum class Imu : std::uint8_t { kLeftForearm, kRightForearm, kLeftLowerLeg, kRightLowerLeg, kHead, kPelvis };
inline constexpr int kRootImu = 5;
// The joint whose global rotation is each IMU's orientation (ji_mask).
inline constexpr std::array<int, kNumImus> kImuJoint = {18, 19, 4, 5, 15, 0};
// The SMPL vertex at each IMU's position (vi_mask).
inline constexpr std::array<int, kNumImus> kImuVertex = {1961, 5424, 1176, 4662, 411, 3021};
std::string_view imu_name(int imu) noexcept;  // "left_forearm", ...

// MediaPipe Pose landmarks: SMPL vertex (mp_mask) and the SMPL joint that overrides it in
// sync_mp3d (-1: no override).
inline constexpr std::array<int, kNumLandmarks> kLandmarkVertex = {
    332,  2809, 2800, 455,  6260, 3634, 3621, 583,  4071, 45,   3557, 1873, 4123, 1652, 5177, 2235, 5670,
    2673, 6133, 2319, 5782, 2746, 6191, 3138, 6528, 1176, 4662, 3381, 6727, 3387, 6787, 3226, 6624};
inline constexpr std::array<int, kNumLandmarks> kLandmarkJointOverride = {
    -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 16, 17, 18, 19, 20, 21,
    -1, -1, -1, -1, -1, -1, 1,  2,  4,  5,  7,  8,  -1, -1, -1, -1};
std::string_view landmark_name(int landmark) noexcept;  // "nose", "left_eye_inner", ...
// The landmarks on the soles: left heel, right heel, left foot index, right foot index.
inline constexpr std::array<int, 4> kSoleLandmarks = {29, 30, 31, 32};

}  // namespace robustcap::body
