#pragma once
// A synthetic SMPL-sized body for tests (never the real SMPL file): vertices scattered around the
// default skeleton, weights concentrated on one or two joints, a dense regressor and shape
// directions, all from a fixed seed.
#include <array>
#include <cstdint>
#include <random>
#include <vector>

#include "body/body_model_builder.h"
#include "robustcap/body/body_model.h"
#include "robustcap/io/npy.h"

namespace robustcap::body::testing {

struct SyntheticSmpl {
  std::array<Vec3f, kNumJoints> joints{};  // J (un-centred, as the file's `J`)
  std::vector<float> v_template;           // [6890,3]
  std::vector<float> weights;              // [6890,24]
  std::vector<float> j_regressor;          // [24,6890]
  std::vector<float> shapedirs;            // [6890,3,10]
  std::vector<std::int32_t> faces;         // [F,3]
};

// weight_scale != 1 makes every vertex's weights sum to weight_scale (the spec's skinning formula
// must still hold exactly).
inline SyntheticSmpl make_synthetic_smpl(std::uint64_t seed = 1, float weight_scale = 1.0f) {
  const BodyModel base = BodyModel::default_body();
  SyntheticSmpl s;
  for (int i = 0; i < kNumJoints; ++i) s.joints[i] = base.rest_joints()[i] + base.pelvis_offset();
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> offset(-0.06f, 0.06f);
  std::uniform_real_distribution<float> split(0.2f, 0.8f);
  std::bernoulli_distribution two_joints(0.4);
  const int V = kNumSmplVertices;
  s.v_template.resize(V * 3);
  s.weights.assign(static_cast<std::size_t>(V) * kNumJoints, 0.0f);
  s.j_regressor.assign(static_cast<std::size_t>(kNumJoints) * V, 0.0f);
  std::array<int, kNumJoints> count{};
  for (int v = 0; v < V; ++v) {
    const int j = v % kNumJoints;
    ++count[j];
    for (int c = 0; c < 3; ++c) s.v_template[v * 3 + c] = s.joints[j][c] + offset(rng);
    if (j > 0 && two_joints(rng)) {
      const float w = split(rng);
      s.weights[v * kNumJoints + j] = w * weight_scale;
      s.weights[v * kNumJoints + kParents[j]] = (1.0f - w) * weight_scale;
    } else {
      s.weights[v * kNumJoints + j] = weight_scale;
    }
  }
  // Joint i regresses from the mean of its own vertices: close to, but not equal to, J.
  for (int v = 0; v < V; ++v) {
    const int j = v % kNumJoints;
    s.j_regressor[static_cast<std::size_t>(j) * V + v] = 1.0f / static_cast<float>(count[j]);
  }
  std::normal_distribution<float> dir(0.0f, 0.01f);
  s.shapedirs.resize(static_cast<std::size_t>(V) * 3 * 10);
  for (auto& x : s.shapedirs) x = dir(rng);
  for (int t = 0; t + 2 < V; t += 3) {
    s.faces.push_back(t);
    s.faces.push_back(t + 1);
    s.faces.push_back(t + 2);
  }
  return s;
}

inline BodyModel build_model(const SyntheticSmpl& s) {
  BodyModelBuilder::Input input;
  input.name = "synthetic";
  input.joints = s.joints;
  input.vertices.resize(kNumSmplVertices);
  for (int v = 0; v < kNumSmplVertices; ++v) {
    input.vertices[v] = Vec3f(s.v_template[v * 3], s.v_template[v * 3 + 1], s.v_template[v * 3 + 2]);
  }
  input.weights = s.weights;
  for (std::size_t f = 0; f + 2 < s.faces.size(); f += 3) input.faces.push_back({s.faces[f], s.faces[f + 1], s.faces[f + 2]});
  return BodyModelBuilder::build(std::move(input));
}

// The .npz layout of body-default.md §2.
inline io::NpzFile make_npz(const SyntheticSmpl& s, bool with_j = true) {
  io::NpzFile npz("synthetic.npz");
  const std::int64_t V = kNumSmplVertices, J = kNumJoints;
  npz.set("v_template", io::NpyArray::from_f32({V, 3}, s.v_template));
  npz.set("f", io::NpyArray::from_i32({static_cast<std::int64_t>(s.faces.size() / 3), 3}, s.faces));
  npz.set("J_regressor", io::NpyArray::from_f32({J, V}, s.j_regressor));
  npz.set("weights", io::NpyArray::from_f32({V, J}, s.weights));
  npz.set("shapedirs", io::NpyArray::from_f32({V, 3, 10}, s.shapedirs));
  std::vector<std::int64_t> kintree(2 * J);
  for (int i = 0; i < J; ++i) {
    kintree[i] = i == 0 ? 4294967295LL : kParents[i];  // SMPL stores the root's parent as uint32 -1
    kintree[J + i] = i;
  }
  npz.set("kintree_table", io::NpyArray::from_i64({2, J}, kintree));
  if (with_j) {
    std::vector<float> joints(J * 3);
    for (int i = 0; i < J; ++i) {
      for (int c = 0; c < 3; ++c) joints[i * 3 + c] = s.joints[i][c];
    }
    npz.set("J", io::NpyArray::from_f32({J, 3}, joints));
  }
  return npz;
}

}  // namespace robustcap::body::testing
