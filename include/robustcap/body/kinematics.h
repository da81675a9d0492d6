#pragma once
// Forward and inverse kinematics of the 24-joint body (spec §1.4-1.6) and body sites.
//
// All functions write into caller-owned spans and never allocate. Rotations are row-major 3x3
// matrices acting on column vectors. "local" = joint relative to its parent (local[0] = global root
// orientation), "global" = joint orientation in the world (or whichever frame local[0] is in).
#include <span>

#include "robustcap/body/body_model.h"

namespace robustcap::body {

// Spec §1.4: global rotations and joint positions; joints[0] = root_position (the pelvis joint,
// not SMPL's transl).
void forward_kinematics(const BodyModel& model, std::span<const Mat3f> local, const Vec3f& root_position,
                        std::span<Mat3f> global, std::span<Vec3f> joints);
// Spec §1.5 rotation-only FK (local -> global) and IK (global -> local).
void forward_kinematics_rotations(std::span<const Mat3f> local, std::span<Mat3f> global);
void inverse_kinematics_rotations(std::span<const Mat3f> global, std::span<Mat3f> local);
// Spec §1.6 bone-vector FK from global rotations: p_0 = 0, p_i = p_parent + G_parent * b_i.
void bone_forward_kinematics(const BodyModel& model, std::span<const Mat3f> global, std::span<Vec3f> joints);

// Spec §1.4 step 4 linear blend skinning of every mesh vertex (requires has_mesh()).
// `global` and `joints` are forward_kinematics outputs (joints include the root position).
void skin_vertices(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                   std::span<Vec3f> vertices);

// World position of one site under a posed body (global rotations and joint positions from
// forward_kinematics): the skinned vertex with a mesh, else joint + R_joint * offset.
Vec3f site_position(const BodyModel& model, const Site& site, std::span<const Mat3f> global,
                    std::span<const Vec3f> joints);
// The six IMU sites (spec §1.7).
void imu_positions(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                   std::span<Vec3f> positions);
// sync_mp3d (spec §1.8): the 33 landmark sites with landmarks 11-16, 23-28 replaced by joints
// 16-21, 1-2, 4-5, 7-8.
void landmark_positions(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                        std::span<Vec3f> landmarks);
// The raw landmark sites, without the joint overrides (used by the AIST++ misalignment filter).
void raw_landmark_positions(const BodyModel& model, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                            std::span<Vec3f> landmarks);

}  // namespace robustcap::body
