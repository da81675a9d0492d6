#pragma once
// Poses as the VMC protocol (OSC over UDP, https://protocol.vmc.info): what VSeeFace, Warudo, Unity
// EVMC4U and other receivers animate a humanoid avatar from.
//
// One bundle per frame: /VMC/Ext/OK (int 1: model loaded), /VMC/Ext/T (float seconds),
// /VMC/Ext/Root/Pos ("root", position, rotation), then /VMC/Ext/Bone/Pos (name, local position,
// local rotation) for every humanoid bone of kVmcBones. Frames: the pose is taken from the camera
// to the model frame (camera_R_model^T), then to Unity's left-handed Y-up frame by mirroring X
// (SMPL +X is the subject's left, Unity +X the avatar's right): p = (-x, y, z), q = (w, x, -y, -z).
// Root/Pos carries the root position and orientation; Hips then has identity local rotation, and
// every bone's local rotation is its SMPL local rotation (SMPL's rest is a T-pose, as VMC's is).
#include <array>
#include <string_view>

#include "robustcap/body/body_model.h"
#include "robustcap/live/engine.h"
#include "robustcap/live/osc.h"

namespace robustcap::live {

struct VmcBone {
  std::string_view name;  // Unity HumanBodyBones name
  body::Joint joint;      // the SMPL joint driving it
};
// The 22 humanoid bones the 24-joint body drives (SMPL's hand joints 22, 23 have none).
inline constexpr std::array<VmcBone, 22> kVmcBones = {{
    {"Hips", body::Joint::kPelvis},          {"LeftUpperLeg", body::Joint::kLeftHip},
    {"RightUpperLeg", body::Joint::kRightHip}, {"Spine", body::Joint::kSpine1},
    {"LeftLowerLeg", body::Joint::kLeftKnee},  {"RightLowerLeg", body::Joint::kRightKnee},
    {"Chest", body::Joint::kSpine2},         {"LeftFoot", body::Joint::kLeftAnkle},
    {"RightFoot", body::Joint::kRightAnkle},   {"UpperChest", body::Joint::kSpine3},
    {"LeftToes", body::Joint::kLeftFoot},      {"RightToes", body::Joint::kRightFoot},
    {"Neck", body::Joint::kNeck},            {"LeftShoulder", body::Joint::kLeftCollar},
    {"RightShoulder", body::Joint::kRightCollar}, {"Head", body::Joint::kHead},
    {"LeftUpperArm", body::Joint::kLeftShoulder}, {"RightUpperArm", body::Joint::kRightShoulder},
    {"LeftLowerArm", body::Joint::kLeftElbow}, {"RightLowerArm", body::Joint::kRightElbow},
    {"LeftHand", body::Joint::kLeftWrist},     {"RightHand", body::Joint::kRightWrist},
}};

// Writes the frame's bundle into `out` (cleared first). `time_s` is /VMC/Ext/T.
void encode_vmc_frame(const PoseFrame& frame, const body::BodyModel& body, float time_s, OscWriter& out) noexcept;

// The model-frame root orientation and position of a frame (camera_R_model^T applied).
void pose_in_model_frame(const PoseFrame& frame, Mat3f& model_R_root, Vec3f& p_model_root) noexcept;

}  // namespace robustcap::live
