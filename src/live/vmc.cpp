#include "robustcap/live/vmc.h"

#include <cmath>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::live {
namespace {

// SMPL (right-handed, +X left) to Unity (left-handed, +X right): mirror X.
Vec4f unity_quaternion(const Mat3f& R) noexcept {
  const Vec4f q = math::matrix_to_quaternion(R);  // (w, x, y, z)
  return Vec4f(q[0], q[1], -q[2], -q[3]);
}

void bone_message(OscWriter& out, std::string_view name, const Vec3f& p, const Vec4f& q) noexcept {
  out.begin_message(name == "root" ? "/VMC/Ext/Root/Pos" : "/VMC/Ext/Bone/Pos", "sfffffff");
  out.add_string(name);
  out.add_float(-p.x());
  out.add_float(p.y());
  out.add_float(p.z());
  out.add_float(q[1]);  // VMC order: x, y, z, w
  out.add_float(q[2]);
  out.add_float(q[3]);
  out.add_float(q[0]);
  out.end_message();
}

void header(OscWriter& out, float time_s) noexcept {
  out.begin_bundle();
  out.begin_message("/VMC/Ext/OK", "i");
  out.add_int(1);
  out.end_message();
  out.begin_message("/VMC/Ext/T", "f");
  out.add_float(time_s);
  out.end_message();
}

}  // namespace

void VmcOptions::validate() const {
  if (!(scale > 0.0f && scale <= 100.0f))
    throw Error(ErrorKind::kValue, "--vmc-scale: expected a number in (0, 100], got " + std::to_string(scale));
  if (!offset.allFinite()) throw Error(ErrorKind::kValue, "--vmc-offset: expected three finite numbers");
}

void pose_in_model_frame(const PoseFrame& frame, Mat3f& model_R_root, Vec3f& p_model_root) noexcept {
  const Mat3f model_R_camera = frame.camera_R_model.transpose();
  model_R_root = model_R_camera * frame.local_rotations[0];
  p_model_root = model_R_camera * frame.p_camera_root;
}

void encode_vmc_frame(const PoseFrame& frame, const body::BodyModel& body, float time_s, OscWriter& out) noexcept {
  header(out, time_s);
  Mat3f model_R_root;
  Vec3f p_model_root;
  pose_in_model_frame(frame, model_R_root, p_model_root);
  bone_message(out, "root", p_model_root, unity_quaternion(model_R_root));
  for (const VmcBone& bone : kVmcBones) {
    const int j = body::index(bone.joint);
    const Mat3f R = j == 0 ? Mat3f::Identity() : frame.local_rotations[j];
    bone_message(out, bone.name, j == 0 ? Vec3f::Zero() : body.bones()[j], unity_quaternion(R));
  }
}

void encode_vmc_frame(const PoseFrame& frame, const PlacedPose& placed, const body::BodyModel& body,
                      const VmcOptions& options, OscWriter& out) noexcept {
  header(out, static_cast<float>(placed.time_s));
  const Vec3f& p = placed.p_world_root;
  // bone_message mirrors x; the offset is in Unity's frame already, so it is mirrored first.
  const Vec3f root = options.scale * Vec3f(p.x(), 0.0f, p.z()) + Vec3f(-options.offset.x(), options.offset.y(), options.offset.z());
  bone_message(out, "root", root, Vec4f(1, 0, 0, 0));
  for (const VmcBone& bone : kVmcBones) {
    const int j = body::index(bone.joint);
    if (j == 0) {
      bone_message(out, bone.name, Vec3f(0.0f, options.scale * p.y(), 0.0f), unity_quaternion(placed.world_R_root));
    } else {
      bone_message(out, bone.name, options.scale * body.bones()[j], unity_quaternion(frame.local_rotations[j]));
    }
  }
}

}  // namespace robustcap::live
