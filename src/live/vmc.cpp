#include "robustcap/live/vmc.h"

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

}  // namespace

void pose_in_model_frame(const PoseFrame& frame, Mat3f& model_R_root, Vec3f& p_model_root) noexcept {
  const Mat3f model_R_camera = frame.camera_R_model.transpose();
  model_R_root = model_R_camera * frame.local_rotations[0];
  p_model_root = model_R_camera * frame.p_camera_root;
}

void encode_vmc_frame(const PoseFrame& frame, const body::BodyModel& body, float time_s, OscWriter& out) noexcept {
  out.begin_bundle();
  out.begin_message("/VMC/Ext/OK", "i");
  out.add_int(1);
  out.end_message();
  out.begin_message("/VMC/Ext/T", "f");
  out.add_float(time_s);
  out.end_message();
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

}  // namespace robustcap::live
