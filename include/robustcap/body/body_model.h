#pragma once
// The immutable body: rest skeleton, optional SMPL mesh, IMU and landmark sites (spec §1).
//
// The body is root-relative in its rest pose (joint 0 at the origin, spec §1.3), in SMPL's own
// frame (Y up, +X = subject's left, +Z = forward), metres. It is built once (the built-in default
// of body-default.md, or the user's SMPL .npz with shape coefficients) and shared read-only by
// every stream; per-call work lives in caller-owned buffers (kinematics.h).
#include <array>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "robustcap/body/skeleton.h"
#include "robustcap/math/filled.h"
#include "robustcap/math/rotation.h"

namespace robustcap::body {

using math::Mat3f;
using math::Vec3f;

// A point fixed to the body: in the built-in body an offset in the rest frame of one joint; with a
// mesh the skinned rest vertex (weights over joints).
struct Site {
  int vertex = -1;                 // SMPL vertex index when the body has a mesh, else -1
  int joint = 0;                   // built-in body: the joint the offset is attached to
  Vec3f rest_offset = Vec3f::Zero();  // built-in body: rest-pose offset from that joint (body frame)
  // With a mesh: the vertex's rest position (root-relative) and its non-zero skinning weights.
  Vec3f rest_position = Vec3f::Zero();
  std::vector<std::pair<int, float>> weights;
};

class BodyModel {
 public:
  // The SMPL mean-shape rest skeleton of body-default.md with documented joint-attached site
  // offsets (docs/body-sites.md). No mesh.
  static BodyModel default_body();
  // The user's SMPL model converted to .npz (body-default.md §2). With `betas` (any length up to
  // the model's shape components) the shaped body; without, the mean shape using the file's `J`
  // when present (spec §1.3). Throws robustcap::Error naming the file and the entry.
  static BodyModel load_smpl_npz(const std::filesystem::path& path, std::span<const float> betas = {});

  const std::string& name() const noexcept { return name_; }
  // Root-relative rest joints J~ (24).
  const std::array<Vec3f, kNumJoints>& rest_joints() const noexcept { return rest_joints_; }
  // b_0 = J~_0 (= 0), b_i = J~_i - J~_parent(i).
  const std::array<Vec3f, kNumJoints>& bones() const noexcept { return bones_; }
  // Rest joint 0 before centring (the SMPL J_0(betas)); converts SMPL `trans` to the root joint
  // position: root = trans + pelvis_offset (spec §1.4, §6.3).
  const Vec3f& pelvis_offset() const noexcept { return pelvis_offset_; }

  bool has_mesh() const noexcept { return !rest_vertices_.empty(); }
  // Root-relative rest vertices, skinning weights [V][24] row-major, faces.
  const std::vector<Vec3f>& rest_vertices() const noexcept { return rest_vertices_; }
  const std::vector<float>& skin_weights() const noexcept { return skin_weights_; }
  const std::vector<std::array<int, 3>>& faces() const noexcept { return faces_; }
  // The non-zero entries of skin_weights() in compressed rows (built once at load so skinning
  // touches only the joints that move a vertex): vertex v uses entries [row_begin[v], row_begin[v+1]).
  struct SparseWeights {
    std::vector<int> row_begin;  // V + 1 offsets
    std::vector<int> joint;      // joint index of each entry
    std::vector<float> weight;   // weight of each entry
  };
  const SparseWeights& sparse_skin_weights() const noexcept { return sparse_weights_; }

  // The six IMU position sites (spec §1.7) and the 33 raw landmark sites (spec §1.8, before the
  // joint overrides).
  const std::array<Site, kNumImus>& imu_sites() const noexcept { return imu_sites_; }
  const std::array<Site, kNumLandmarks>& landmark_sites() const noexcept { return landmark_sites_; }

  // Leg length, metres, rest pose: the bone lengths hip->knee + knee->ankle + ankle->foot, mean of
  // the left and right legs; used by retargeting.
  float leg_length() const noexcept;
  // Vertical (Y, the body's up axis) distance from the head joint down to the lower foot joint in
  // the rest pose, metres (about 1.50 m for the built-in body).
  float height() const noexcept;

 private:
  std::string name_;
  std::array<Vec3f, kNumJoints> rest_joints_ = math::zero_vectors<kNumJoints>();
  std::array<Vec3f, kNumJoints> bones_ = math::zero_vectors<kNumJoints>();
  Vec3f pelvis_offset_ = Vec3f::Zero();
  std::vector<Vec3f> rest_vertices_;
  std::vector<float> skin_weights_;
  std::vector<std::array<int, 3>> faces_;
  SparseWeights sparse_weights_;
  std::array<Site, kNumImus> imu_sites_{};
  std::array<Site, kNumLandmarks> landmark_sites_{};
  friend class BodyModelBuilder;
};

}  // namespace robustcap::body
