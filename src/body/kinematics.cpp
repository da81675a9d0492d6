// Forward / inverse kinematics, skinning and body sites (spec §1.4-1.8). No allocation: every output
// is a caller-owned span and the per-joint scratch lives on the stack.
#include "robustcap/body/kinematics.h"

#include <array>
#include <cassert>

namespace robustcap::body {

namespace {

// Spec §1.4 step 4 for one point with the given weights: sum_i w_i (R_i (x - J~_i) + p_i) + t,
// where p_i = joints[i] - t is G_i's translation before the root translation is added. With
// weights that do not sum to 1 the root translation is still added once, exactly as the spec's
// "A_v [V; 1] plus t".
template <typename Weights>
Vec3f skin_point(const BodyModel& model, const Vec3f& rest_position, const Weights& weights,
                 std::span<const Mat3f> global, std::span<const Vec3f> joints) {
  const Vec3f& t = joints[0];  // p_0 = b_0 = 0 for the root-relative body, so joints[0] = t
  const auto& rest = model.rest_joints();
  Vec3f sum = Vec3f::Zero();
  for (const auto& [joint, w] : weights) {
    sum += w * (global[joint] * (rest_position - rest[joint]) + (joints[joint] - t));
  }
  return sum + t;
}

}  // namespace

void forward_kinematics(const BodyModel& model, std::span<const Mat3f> local, const Vec3f& root_position,
                        std::span<Mat3f> global, std::span<Vec3f> joints) {
  assert(local.size() >= kNumJoints && global.size() >= kNumJoints && joints.size() >= kNumJoints);
  const auto& bones = model.bones();
  global[0] = local[0];
  joints[0] = bones[0] + root_position;
  for (int i = 1; i < kNumJoints; ++i) {
    const int parent = kParents[i];
    global[i] = global[parent] * local[i];
    joints[i] = joints[parent] + global[parent] * bones[i];
  }
}

void forward_kinematics_rotations(std::span<const Mat3f> local, std::span<Mat3f> global) {
  assert(local.size() >= kNumJoints && global.size() >= kNumJoints);
  global[0] = local[0];
  for (int i = 1; i < kNumJoints; ++i) global[i] = global[kParents[i]] * local[i];
}

void inverse_kinematics_rotations(std::span<const Mat3f> global, std::span<Mat3f> local) {
  assert(local.size() >= kNumJoints && global.size() >= kNumJoints);
  local[0] = global[0];
  for (int i = 1; i < kNumJoints; ++i) local[i] = global[kParents[i]].transpose() * global[i];
}

void bone_forward_kinematics(const BodyModel& model, std::span<const Mat3f> global, std::span<Vec3f> joints) {
  assert(global.size() >= kNumJoints && joints.size() >= kNumJoints);
  const auto& bones = model.bones();
  joints[0] = Vec3f::Zero();
  for (int i = 1; i < kNumJoints; ++i) {
    const int parent = kParents[i];
    joints[i] = joints[parent] + global[parent] * bones[i];
  }
}

void skin_vertices(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                   std::span<Vec3f> vertices) {
  const auto& rest_vertices = model.rest_vertices();
  assert(model.has_mesh() && vertices.size() >= rest_vertices.size());
  assert(global.size() >= kNumJoints && joints.size() >= kNumJoints);
  const auto& sparse = model.sparse_skin_weights();
  const auto& rest = model.rest_joints();
  const Vec3f t = joints[0];

  // A_i = [R_i | p_i - R_i J~_i], once per joint, so each vertex costs one 3x4 product per weight.
  std::array<Mat3f, kNumJoints> rotation;
  std::array<Vec3f, kNumJoints> translation;
  for (int i = 0; i < kNumJoints; ++i) {
    rotation[i] = global[i];
    translation[i] = (joints[i] - t) - global[i] * rest[i];
  }

  const std::size_t num_vertices = rest_vertices.size();
  for (std::size_t v = 0; v < num_vertices; ++v) {
    Mat3f blended_rotation = Mat3f::Zero();
    Vec3f blended_translation = Vec3f::Zero();
    for (int e = sparse.row_begin[v]; e < sparse.row_begin[v + 1]; ++e) {
      const int joint = sparse.joint[e];
      const float w = sparse.weight[e];
      blended_rotation += w * rotation[joint];
      blended_translation += w * translation[joint];
    }
    vertices[v] = blended_rotation * rest_vertices[v] + blended_translation + t;
  }
}

Vec3f site_position(const BodyModel& model, const Site& site, std::span<const Mat3f> global,
                    std::span<const Vec3f> joints) {
  if (site.vertex >= 0) return skin_point(model, site.rest_position, site.weights, global, joints);
  return joints[site.joint] + global[site.joint] * site.rest_offset;
}

void imu_positions(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                   std::span<Vec3f> positions) {
  assert(positions.size() >= kNumImus);
  const auto& sites = model.imu_sites();
  for (int i = 0; i < kNumImus; ++i) positions[i] = site_position(model, sites[i], global, joints);
}

void raw_landmark_positions(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                            std::span<Vec3f> landmarks) {
  assert(landmarks.size() >= kNumLandmarks);
  const auto& sites = model.landmark_sites();
  for (int i = 0; i < kNumLandmarks; ++i) landmarks[i] = site_position(model, sites[i], global, joints);
}

void landmark_positions(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                        std::span<Vec3f> landmarks) {
  assert(landmarks.size() >= kNumLandmarks);
  const auto& sites = model.landmark_sites();
  for (int i = 0; i < kNumLandmarks; ++i) {
    const int joint = kLandmarkJointOverride[i];
    landmarks[i] = joint >= 0 ? joints[joint] : site_position(model, sites[i], global, joints);
  }
}

}  // namespace robustcap::body
