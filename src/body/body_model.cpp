// The immutable body: built-in default skeleton (body-default.md §1), the SMPL .npz loader
// (body-default.md §2, spec §1.1-1.3) and the IMU / landmark sites (spec §1.7, §1.8).
#include "robustcap/body/body_model.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <string>
#include <utility>

#include "body/body_model_builder.h"
#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"

namespace robustcap::body {

namespace {

// body-default.md §1: SMPL mean-shape rest joints (model frame, before centring), metres.
constexpr float kDefaultJoints[kNumJoints][3] = {
    {-0.0018f, -0.2233f, 0.0282f},  {0.0677f, -0.3147f, 0.0214f},   {-0.0695f, -0.3138f, 0.0239f},
    {-0.0043f, -0.1143f, 0.0015f},  {0.1020f, -0.6899f, 0.0169f},   {-0.1078f, -0.6964f, 0.0150f},
    {0.0012f, 0.0209f, 0.0026f},    {0.0884f, -1.0879f, -0.0268f},  {-0.0920f, -1.0948f, -0.0273f},
    {0.0027f, 0.0738f, 0.0280f},    {0.1148f, -1.1437f, 0.0925f},   {-0.1174f, -1.1429f, 0.0960f},
    {-0.0001f, 0.2877f, -0.0149f},  {0.0815f, 0.1955f, -0.0061f},   {-0.0791f, 0.1926f, -0.0106f},
    {0.0051f, 0.3527f, 0.0364f},    {0.1725f, 0.2260f, -0.0150f},   {-0.1751f, 0.2252f, -0.0197f},
    {0.4321f, 0.2132f, -0.0425f},   {-0.4288f, 0.2119f, -0.0411f},  {0.6813f, 0.2222f, -0.0437f},
    {-0.6841f, 0.2197f, -0.0467f},  {0.7653f, 0.2140f, -0.0586f},   {-0.7687f, 0.2136f, -0.0570f}};

// A joint-attached site of the built-in body: offset in the rest frame of `joint` (rest global
// rotations are the identity, so this is also the body frame). docs/body-sites.md explains each.
struct DefaultSite {
  Joint joint;
  float x, y, z;
};

constexpr DefaultSite kDefaultImuSites[kNumImus] = {
    {Joint::kLeftElbow, 0.200f, 0.045f, -0.001f},   // left forearm, 5 cm above the wrist, back of the forearm
    {Joint::kRightElbow, -0.200f, 0.045f, -0.001f},  // right forearm
    {Joint::kLeftKnee, 0.000f, -0.030f, 0.055f},     // left lower leg, just below the knee, front
    {Joint::kRightKnee, 0.000f, -0.030f, 0.055f},    // right lower leg
    {Joint::kHead, 0.000f, 0.190f, 0.015f},          // head, top of the skull
    {Joint::kPelvis, 0.000f, 0.030f, -0.110f},       // pelvis, lower back
};

constexpr DefaultSite kDefaultLandmarkSites[kNumLandmarks] = {
    {Joint::kHead, 0.000f, 0.075f, 0.115f},           // 0 nose tip
    {Joint::kHead, 0.015f, 0.110f, 0.100f},           // 1 left eye inner
    {Joint::kHead, 0.032f, 0.112f, 0.095f},           // 2 left eye
    {Joint::kHead, 0.047f, 0.110f, 0.085f},           // 3 left eye outer
    {Joint::kHead, -0.015f, 0.110f, 0.100f},          // 4 right eye inner
    {Joint::kHead, -0.032f, 0.112f, 0.095f},          // 5 right eye
    {Joint::kHead, -0.047f, 0.110f, 0.085f},          // 6 right eye outer
    {Joint::kHead, 0.075f, 0.080f, 0.010f},           // 7 left ear
    {Joint::kHead, -0.075f, 0.080f, 0.010f},          // 8 right ear
    {Joint::kHead, 0.025f, 0.035f, 0.100f},           // 9 mouth left
    {Joint::kHead, -0.025f, 0.035f, 0.100f},          // 10 mouth right
    {Joint::kLeftShoulder, 0.000f, 0.050f, -0.010f},   // 11 left shoulder (top of the deltoid)
    {Joint::kRightShoulder, 0.000f, 0.050f, -0.010f},  // 12 right shoulder
    {Joint::kLeftElbow, 0.000f, 0.000f, -0.040f},      // 13 left elbow (olecranon, behind in T-pose)
    {Joint::kRightElbow, 0.000f, 0.000f, -0.040f},     // 14 right elbow
    {Joint::kLeftWrist, 0.000f, 0.025f, 0.000f},       // 15 left wrist (back of the wrist)
    {Joint::kRightWrist, 0.000f, 0.025f, 0.000f},      // 16 right wrist
    {Joint::kLeftHand, 0.070f, -0.010f, -0.035f},      // 17 left pinky tip
    {Joint::kRightHand, -0.070f, -0.010f, -0.035f},    // 18 right pinky tip
    {Joint::kLeftHand, 0.085f, -0.010f, 0.025f},       // 19 left index tip
    {Joint::kRightHand, -0.085f, -0.010f, 0.025f},     // 20 right index tip
    {Joint::kLeftWrist, 0.075f, -0.020f, 0.065f},      // 21 left thumb tip
    {Joint::kRightWrist, -0.075f, -0.020f, 0.065f},    // 22 right thumb tip
    {Joint::kLeftHip, 0.050f, 0.000f, 0.000f},         // 23 left hip (outer side)
    {Joint::kRightHip, -0.050f, 0.000f, 0.000f},       // 24 right hip
    {Joint::kLeftKnee, 0.000f, -0.030f, 0.055f},       // 25 left knee: vertex 1176, the left lower-leg IMU site
    {Joint::kRightKnee, 0.000f, -0.030f, 0.055f},      // 26 right knee: vertex 4662, the right lower-leg IMU site
    {Joint::kLeftAnkle, 0.035f, 0.000f, 0.000f},       // 27 left ankle (lateral malleolus)
    {Joint::kRightAnkle, -0.035f, 0.000f, 0.000f},     // 28 right ankle
    {Joint::kLeftAnkle, 0.000f, -0.060f, -0.055f},     // 29 left heel
    {Joint::kRightAnkle, 0.000f, -0.060f, -0.055f},    // 30 right heel
    {Joint::kLeftFoot, 0.015f, -0.020f, 0.080f},       // 31 left foot index (toes)
    {Joint::kRightFoot, -0.015f, -0.020f, 0.080f},     // 32 right foot index
};

Site joint_site(const DefaultSite& d, const std::array<Vec3f, kNumJoints>& rest_joints) {
  Site site;
  site.joint = index(d.joint);
  site.rest_offset = Vec3f(d.x, d.y, d.z);
  site.rest_position = rest_joints[site.joint] + site.rest_offset;
  return site;
}

Site mesh_site(int vertex, const std::vector<Vec3f>& rest_vertices, const std::vector<float>& weights,
               const std::array<Vec3f, kNumJoints>& rest_joints) {
  Site site;
  site.vertex = vertex;
  site.rest_position = rest_vertices[vertex];
  float best = -1;
  for (int j = 0; j < kNumJoints; ++j) {
    const float w = weights[static_cast<std::size_t>(vertex) * kNumJoints + j];
    if (w != 0.0f) site.weights.emplace_back(j, w);
    if (w > best) {
      best = w;
      site.joint = j;
    }
  }
  // The dominant joint and offset are informational (the mesh site is skinned with its weights).
  site.rest_offset = site.rest_position - rest_joints[site.joint];
  return site;
}

}  // namespace

BodyModel BodyModelBuilder::build(Input input) {
  BodyModel model;
  model.name_ = std::move(input.name);
  model.pelvis_offset_ = input.joints[0];
  for (int i = 0; i < kNumJoints; ++i) model.rest_joints_[i] = input.joints[i] - model.pelvis_offset_;
  model.bones_[0] = model.rest_joints_[0];  // = 0
  for (int i = 1; i < kNumJoints; ++i) model.bones_[i] = model.rest_joints_[i] - model.rest_joints_[kParents[i]];

  const std::size_t num_vertices = input.vertices.size();
  if (num_vertices == 0) {
    for (int i = 0; i < kNumImus; ++i) model.imu_sites_[i] = joint_site(kDefaultImuSites[i], model.rest_joints_);
    for (int i = 0; i < kNumLandmarks; ++i) {
      model.landmark_sites_[i] = joint_site(kDefaultLandmarkSites[i], model.rest_joints_);
    }
    return model;
  }

  assert(num_vertices == static_cast<std::size_t>(kNumSmplVertices));
  assert(input.weights.size() == num_vertices * kNumJoints);
  model.rest_vertices_ = std::move(input.vertices);
  for (auto& v : model.rest_vertices_) v -= model.pelvis_offset_;
  model.skin_weights_ = std::move(input.weights);
  model.faces_ = std::move(input.faces);

  auto& sparse = model.sparse_weights_;
  sparse.row_begin.reserve(num_vertices + 1);
  sparse.row_begin.push_back(0);
  for (std::size_t v = 0; v < num_vertices; ++v) {
    for (int j = 0; j < kNumJoints; ++j) {
      const float w = model.skin_weights_[v * kNumJoints + j];
      if (w != 0.0f) {
        sparse.joint.push_back(j);
        sparse.weight.push_back(w);
      }
    }
    sparse.row_begin.push_back(static_cast<int>(sparse.joint.size()));
  }

  for (int i = 0; i < kNumImus; ++i) {
    model.imu_sites_[i] = mesh_site(kImuVertex[i], model.rest_vertices_, model.skin_weights_, model.rest_joints_);
  }
  for (int i = 0; i < kNumLandmarks; ++i) {
    model.landmark_sites_[i] =
        mesh_site(kLandmarkVertex[i], model.rest_vertices_, model.skin_weights_, model.rest_joints_);
  }
  return model;
}

BodyModel BodyModel::default_body() {
  BodyModelBuilder::Input input;
  input.name = "default";
  for (int i = 0; i < kNumJoints; ++i) {
    input.joints[i] = Vec3f(kDefaultJoints[i][0], kDefaultJoints[i][1], kDefaultJoints[i][2]);
  }
  return BodyModelBuilder::build(std::move(input));
}

namespace {

void require_finite(const io::NpzFile& npz, std::string_view key, std::span<const float> values) {
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      throw Error(ErrorKind::kValue, npz.source() + ": " + std::string(key) + " element " + std::to_string(i) +
                                         " is not finite, expected finite values");
    }
  }
}

}  // namespace

BodyModel BodyModel::load_smpl_npz(const std::filesystem::path& path, std::span<const float> betas) {
  const io::NpzFile npz = io::read_npz(path);
  const std::string& source = npz.source();
  constexpr std::int64_t V = kNumSmplVertices;
  constexpr std::int64_t J = kNumJoints;

  const std::vector<float> v_template = npz.f32("v_template", {V, 3});
  const std::vector<float> j_regressor = npz.f32("J_regressor", {J, V});
  std::vector<float> weights = npz.f32("weights", {V, J});
  const io::NpyArray& shapedirs_array = npz.at_shape("shapedirs", {V, 3, -1});
  const std::int64_t num_shape = shapedirs_array.shape[2];
  const std::vector<std::int64_t> faces_flat = npz.at_shape("f", {-1, 3}).to_i64(source + ": f");
  const std::vector<std::int64_t> kintree = npz.at_shape("kintree_table", {2, J}).to_i64(source + ": kintree_table");
  // posedirs is unused (no pose blend shapes, spec §1.1) but a present one must still be SMPL's.
  if (npz.contains("posedirs")) npz.at_shape("posedirs", {V, 3, 207});
  require_finite(npz, "v_template", v_template);
  require_finite(npz, "J_regressor", j_regressor);
  require_finite(npz, "weights", weights);

  // The tree is fixed in code (skeleton.h); a file with another tree is not an SMPL body.
  for (int i = 1; i < kNumJoints; ++i) {
    if (kintree[i] != kParents[i]) {
      throw Error(ErrorKind::kValue, source + ": kintree_table gives joint " + std::to_string(i) + " parent " +
                                         std::to_string(kintree[i]) + ", expected " + std::to_string(kParents[i]));
    }
  }

  BodyModelBuilder::Input input;
  input.name = path.filename().string();
  input.faces.resize(faces_flat.size() / 3);
  for (std::size_t i = 0; i < faces_flat.size(); ++i) {
    if (faces_flat[i] < 0 || faces_flat[i] >= V) {
      throw Error(ErrorKind::kValue, source + ": f face " + std::to_string(i / 3) + " has vertex " +
                                         std::to_string(faces_flat[i]) + ", expected 0.." + std::to_string(V - 1));
    }
    input.faces[i / 3][i % 3] = static_cast<int>(faces_flat[i]);
  }

  if (static_cast<std::int64_t>(betas.size()) > num_shape) {
    throw Error(ErrorKind::kShape, source + ": " + std::to_string(betas.size()) + " betas given, expected at most " +
                                       std::to_string(num_shape) + " (shapedirs is " + shapedirs_array.shape_text() +
                                       ")");
  }
  for (std::size_t k = 0; k < betas.size(); ++k) {
    if (!std::isfinite(betas[k])) {
      throw Error(ErrorKind::kValue, "betas[" + std::to_string(k) + "] is not finite, expected a finite value");
    }
  }

  // Accumulate in double: J = J_regressor V sums 6890 products per coordinate.
  std::vector<double> vertices(v_template.begin(), v_template.end());
  if (!betas.empty()) {
    const std::vector<float> shapedirs = shapedirs_array.to_f32(source + ": shapedirs");
    require_finite(npz, "shapedirs", shapedirs);
    for (std::int64_t vc = 0; vc < V * 3; ++vc) {
      double offset = 0;
      for (std::size_t k = 0; k < betas.size(); ++k) {
        offset += static_cast<double>(shapedirs[vc * num_shape + static_cast<std::int64_t>(k)]) * betas[k];
      }
      vertices[vc] += offset;
    }
  }

  const bool use_file_joints = betas.empty() && npz.contains("J");
  if (use_file_joints) {
    // Spec §1.3: the mean shape uses the file's J directly, not re-regressed joints.
    const std::vector<float> joints = npz.f32("J", {J, 3});
    require_finite(npz, "J", joints);
    for (int i = 0; i < kNumJoints; ++i) input.joints[i] = Vec3f(joints[3 * i], joints[3 * i + 1], joints[3 * i + 2]);
  } else {
    for (int i = 0; i < kNumJoints; ++i) {
      double sum[3] = {0, 0, 0};
      for (std::int64_t v = 0; v < V; ++v) {
        const double w = j_regressor[i * V + v];
        if (w == 0) continue;
        for (int c = 0; c < 3; ++c) sum[c] += w * vertices[v * 3 + c];
      }
      input.joints[i] = Vec3f(static_cast<float>(sum[0]), static_cast<float>(sum[1]), static_cast<float>(sum[2]));
    }
  }

  input.vertices.resize(V);
  for (std::int64_t v = 0; v < V; ++v) {
    input.vertices[v] = Vec3f(static_cast<float>(vertices[v * 3]), static_cast<float>(vertices[v * 3 + 1]),
                              static_cast<float>(vertices[v * 3 + 2]));
  }
  input.weights = std::move(weights);
  return BodyModelBuilder::build(std::move(input));
}

float BodyModel::leg_length() const noexcept {
  auto leg = [this](Joint knee, Joint ankle, Joint foot) {
    return bones_[index(knee)].norm() + bones_[index(ankle)].norm() + bones_[index(foot)].norm();
  };
  return 0.5f * (leg(Joint::kLeftKnee, Joint::kLeftAnkle, Joint::kLeftFoot) +
                 leg(Joint::kRightKnee, Joint::kRightAnkle, Joint::kRightFoot));
}

float BodyModel::height() const noexcept {
  const float foot_y = std::min(rest_joints_[index(Joint::kLeftFoot)].y(), rest_joints_[index(Joint::kRightFoot)].y());
  return rest_joints_[index(Joint::kHead)].y() - foot_y;
}

}  // namespace robustcap::body
