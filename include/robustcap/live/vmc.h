#pragma once
// Poses as the VMC protocol (OSC over UDP, https://protocol.vmc.info): what VSeeFace, Warudo, Unity
// EVMC4U and other receivers animate a humanoid avatar from.
//
// One bundle per frame: /VMC/Ext/OK (int 1: model loaded), /VMC/Ext/T (float seconds),
// /VMC/Ext/Root/Pos ("root", position, rotation), then /VMC/Ext/Bone/Pos (name, local position,
// local rotation) for every humanoid bone of kVmcBones. Unity's frame is left-handed and Y up with
// the avatar facing +Z and +X its right; SMPL's is right-handed with +X the subject's left, so a
// right-handed Y-up pose goes to Unity by mirroring X: p = (-x, y, z), q = (w, x, -y, -z). Every
// bone's local rotation is its SMPL local rotation so mirrored: SMPL's rest is a T-pose with every
// joint frame along the body's axes, as a normalised VRM humanoid's (identity local rotations in
// the T-pose), which VSeeFace, VirtualMotionCapture and EVMC4U animate. Local positions are the
// body's bone offsets, mirrored (receivers that apply bone positions get the body's proportions).
//
// In the output frame (encode_vmc_frame with a PlacedPose, docs/output-frame.md): Root/Pos is the
// avatar's root on the floor under the pelvis, (x, 0, z) with identity rotation, and Hips carries
// the pelvis height as its local position (0, y, 0) and the root orientation as its local rotation.
// A receiver that applies root and bone positions (EVMC4U's default) gets the pose exactly; one that
// applies rotations only still stands on the floor and faces the right way. /VMC/Ext/T is the
// placed pose's clock (the readings' timestamps). VmcOptions::scale multiplies every position (an
// avatar `scale` times the body's size keeps its feet on the floor and its stride), then
// VmcOptions::offset moves Root/Pos.
//
// The legacy form (encode_vmc_frame without a PlacedPose, serve --origin camera): the pose taken
// from the camera to the calibration's model frame (camera_R_model^T), Root/Pos = the root position
// and orientation there, Hips identity at zero, /VMC/Ext/T = frame / 60.
#include <array>
#include <string_view>

#include "robustcap/body/body_model.h"
#include "robustcap/live/engine.h"
#include "robustcap/live/osc.h"
#include "robustcap/live/output_frame.h"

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

struct VmcOptions {
  float scale = 1.0f;                  // every position multiplied: an avatar `scale` times the body's height
  Vec3f offset = Vec3f::Zero();        // added to Root/Pos after scaling, Unity frame, metres
  // Throws robustcap::Error(kValue): scale outside (0, 100], a non-finite offset.
  void validate() const;
};

// The legacy bundle (model frame, camera-relative root) into `out` (cleared first); `time_s` is
// /VMC/Ext/T.
void encode_vmc_frame(const PoseFrame& frame, const body::BodyModel& body, float time_s, OscWriter& out) noexcept;

// The bundle of a pose placed in the output frame (output_frame.h) into `out` (cleared first).
void encode_vmc_frame(const PoseFrame& frame, const PlacedPose& placed, const body::BodyModel& body,
                      const VmcOptions& options, OscWriter& out) noexcept;

// The model-frame root orientation and position of a frame (camera_R_model^T applied).
void pose_in_model_frame(const PoseFrame& frame, Mat3f& model_R_root, Vec3f& p_model_root) noexcept;

}  // namespace robustcap::live
