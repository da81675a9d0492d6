#pragma once
// Shared helpers of the fusion tests: the authors' reference vectors (tests/data/reference/w64,
// copied from the authors' outputs) turned into SensorFrames.
#include <filesystem>
#include <string>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/io/npy.h"

namespace robustcap::fusion::testing {

inline std::filesystem::path data_dir() { return std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR); }
inline std::filesystem::path reference_dir() { return data_dir() / "reference" / "w64"; }
inline std::filesystem::path reference_body_path() { return data_dir() / "reference" / "smpl_synth.npz"; }

inline const std::vector<std::string>& reference_sequences() {
  static const std::vector<std::string> names = {"seq_a_first_frame", "seq_b_first_tran", "seq_c_long_occlusion",
                                                 "seq_d_first_frame_occluded"};
  return names;
}

// One reference sequence with its float arrays decoded once.
struct ReferenceSequence {
  io::NpzFile npz;
  int frames = 0;
  std::vector<float> j2dc, accc, oric, first_tran;
  std::vector<std::int64_t> first_frame, has_first_tran;
  math::Vec3f gravity = math::Vec3f::Zero();

  explicit ReferenceSequence(const std::string& name) : npz(io::read_npz(reference_dir() / (name + ".npz"))) {
    j2dc = npz.at("j2dc").to_f32();
    accc = npz.at("accc").to_f32();
    oric = npz.at("oric").to_f32();
    first_tran = npz.at("first_tran").to_f32();
    first_frame = npz.at("first_frame").to_i64();
    has_first_tran = npz.at("has_first_tran").to_i64();
    frames = static_cast<int>(npz.at("j2dc").shape[0]);
    const auto g = npz.at("gravityc").to_f32();
    gravity = math::Vec3f(g[0], g[1], g[2]);
  }

  void frame(int t, SensorFrame& f, FrameOptions& fo) const {
    for (int n = 0; n < body::kNumLandmarks; ++n)
      for (int d = 0; d < 3; ++d) f.kp2d[n][d] = j2dc[(t * 33 + n) * 3 + d];
    for (int i = 0; i < body::kNumImus; ++i) {
      for (int d = 0; d < 3; ++d) f.acc_camera[i][d] = accc[(t * 6 + i) * 3 + d];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) f.camera_R_bone[i](r, c) = oric[((t * 6 + i) * 3 + r) * 3 + c];
    }
    fo.first_frame = first_frame[t] != 0;
    fo.first_tran.reset();
    if (has_first_tran[t])
      fo.first_tran = math::Vec3f(first_tran[t * 3], first_tran[t * 3 + 1], first_tran[t * 3 + 2]);
  }
};

}  // namespace robustcap::fusion::testing
