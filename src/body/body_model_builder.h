#pragma once
// Private: assembles a BodyModel from plain arrays (the built-in table, a parsed SMPL .npz, or a
// synthetic mesh in tests). The public entry points are BodyModel::default_body/load_smpl_npz.
#include <array>
#include <string>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/math/filled.h"

namespace robustcap::body {

class BodyModelBuilder {
 public:
  // The arrays in the model's frame before centring (SMPL J and V, metres).
  struct Input {
    std::string name;
    std::array<Vec3f, kNumJoints> joints = math::zero_vectors<kNumJoints>();  // J (joint 0 becomes pelvis_offset)
    std::vector<Vec3f> vertices;             // V; empty = no mesh (then weights and faces are empty too)
    std::vector<float> weights;              // [V][24] row-major
    std::vector<std::array<int, 3>> faces;
  };

  // Centres joints and vertices on joint 0 (spec §1.3), derives bones, the sparse weights and, with
  // a mesh, the IMU/landmark sites at their SMPL vertices. Without a mesh the sites are the
  // documented joint-attached offsets of docs/body-sites.md. Preconditions (checked by the
  // loaders, asserted here): weights.size() == 24 * vertices.size(), vertices.size() == 6890 when
  // non-empty, face indices in range.
  static BodyModel build(Input input);
};

}  // namespace robustcap::body
