// Faithfulness: the estimator against the authors' own outputs (reference vectors w64), frame by
// frame, every intermediate and branch, from the .pt checkpoint and from its safetensors copy.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <unistd.h>

#include "fusion/reference_support.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::fusion {
namespace {

using testing::ReferenceSequence;

constexpr double kRootFrameTol = 1e-5;    // rotations, probabilities, root-frame joints
constexpr double kCameraFrameTol = 1e-4;  // camera-frame positions (about 10 m from the camera)

// Worst absolute error per recorded value over one sequence.
struct Worst {
  std::map<std::string, double> err;
  void add(const std::string& key, double e) {
    double& w = err[key];
    if (e > w) w = e;
  }
};

class ReferenceCompare {
 public:
  ReferenceCompare(const ReferenceSequence& seq, Worst& worst) : seq_(seq), worst_(worst) {}

  // Compares n floats of `key` at frame t (NaN in the reference = not computed: must not be used).
  template <typename Getter>
  void floats(const char* key, int t, int n, double tol, Getter got) {
    const auto& arr = cache(key);
    for (int i = 0; i < n; ++i) {
      const double ref = arr[static_cast<std::size_t>(t) * n + i];
      ASSERT_FALSE(std::isnan(ref)) << key << " frame " << t << " is NaN in the reference but was computed";
      const double e = std::abs(static_cast<double>(got(i)) - ref);
      worst_.add(key, e);
      ASSERT_LE(e, tol) << key << " frame " << t << " element " << i << ": got " << got(i) << ", expected " << ref;
    }
  }
  bool is_nan(const char* key, int t, int n) {
    const auto& arr = cache(key);
    return std::isnan(arr[static_cast<std::size_t>(t) * n]);
  }
  bool flag(const char* key, int t) { return seq_.npz.at(key).to_i64()[t] != 0; }
  std::int64_t integer(const char* key, int t) { return ints(key)[t]; }

 private:
  const std::vector<double>& cache(const char* key) {
    auto it = f_.find(key);
    if (it == f_.end()) it = f_.emplace(key, seq_.npz.at(key).to_f64()).first;
    return it->second;
  }
  const std::vector<std::int64_t>& ints(const char* key) {
    auto it = i_.find(key);
    if (it == i_.end()) it = i_.emplace(key, seq_.npz.at(key).to_i64()).first;
    return it->second;
  }
  const ReferenceSequence& seq_;
  Worst& worst_;
  std::map<std::string, std::vector<double>> f_;
  std::map<std::string, std::vector<std::int64_t>> i_;
};

void run_sequence(const MethodWeights& weights, const body::BodyModel& body, const std::string& name,
                  const std::string& label) {
  SCOPED_TRACE(name);
  const ReferenceSequence seq(name);
  Estimator estimator(weights, body);
  estimator.reset();
  estimator.set_gravity(seq.gravity);
  Worst worst;
  ReferenceCompare cmp(seq, worst);
  SensorFrame frame;
  FrameOptions fo;
  Estimate e;
  int feedback_frame = -1;
  for (int t = 0; t < seq.frames; ++t) {
    SCOPED_TRACE("frame " + std::to_string(t));
    seq.frame(t, frame, fo);
    const Status st = estimator.step(frame, fo, e);
    ASSERT_TRUE(st.ok()) << st.message();
    const Branches& b = e.branches;

    cmp.floats("c", t, 1, 1e-6, [&](int) { return e.confidence; });
    cmp.floats("pose", t, 24 * 9, kRootFrameTol, [&](int i) { return e.local_rotations[i / 9](i % 9 / 3, i % 3); });
    cmp.floats("tran", t, 3, kCameraFrameTol, [&](int i) { return e.p_camera_root[i]; });
    cmp.floats("contact", t, 2, kRootFrameTol, [&](int i) { return e.contact[i]; });
    cmp.floats("j3dr_i", t, 69, kRootFrameTol, [&](int i) { return e.inertial_joints_root[i / 3][i % 3]; });
    cmp.floats("vr", t, 3, kRootFrameTol, [&](int i) { return e.root_velocity_div3_root[i]; });
    cmp.floats("j3dr", t, 69, kRootFrameTol, [&](int i) { return e.fused_joints_root[i / 3][i % 3]; });
    cmp.floats("poseg6d", t, 144, kRootFrameTol, [&](int i) { return e.global_6d_root[i]; });
    cmp.floats("pfoot", t, 6, kRootFrameTol, [&](int i) { return e.foot_offsets_camera[i / 3][i % 3]; });
    cmp.floats("disp", t, 3, kRootFrameTol, [&](int i) { return e.root_displacement_camera[i]; });
    cmp.floats("tran_disp", t, 3, kCameraFrameTol, [&](int i) { return e.root_after_displacement[i]; });
    cmp.floats("tran_blend", t, 3, kCameraFrameTol, [&](int i) { return e.root_after_blend[i]; });
    cmp.floats("tran_floor", t, 3, kCameraFrameTol, [&](int i) { return e.root_after_floor[i]; });
    cmp.floats("tran_override", t, 3, kCameraFrameTol, [&](int i) { return e.root_after_override[i]; });
    cmp.floats("tran_reproj", t, 3, kCameraFrameTol, [&](int i) { return e.root_after_reprojection[i]; });
    cmp.floats("m33", t, 99, kCameraFrameTol, [&](int i) { return e.synthetic_landmarks_camera[i / 3][i % 3]; });
    cmp.floats("jw", t, 72, kCameraFrameTol, [&](int i) { return e.synthetic_joints_camera[i / 3][i % 3]; });
    ASSERT_EQ(b.visual, !cmp.is_nan("j3dc", t, 69));
    if (b.visual) cmp.floats("j3dc", t, 69, kRootFrameTol, [&](int i) { return e.visual_joints_camera[i / 3][i % 3]; });
    ASSERT_EQ(e.has_visual_root, !cmp.is_nan("pc", t, 3));
    if (e.has_visual_root) cmp.floats("pc", t, 3, kCameraFrameTol, [&](int i) { return e.visual_root_camera[i]; });
    // k_lerp: the reference derives it from the float32 torch mean, here from the float64 mean.
    if (b.lerp) cmp.floats("k_lerp", t, 1, 1e-5, [&](int) { return e.visual_weight; });
    if (b.vision_updater)
      cmp.floats("upd_rnn4_out", t, 69, kRootFrameTol, [&](int i) { return e.updater_visual_joints_camera[i / 3][i % 3]; });

    const std::pair<const char*, bool> flags[] = {
        {"br_visual", b.visual}, {"br_rnn6_first_frame", b.rnn6_first_frame}, {"br_high", b.high},
        {"br_lerp", b.lerp}, {"br_low", b.low}, {"br_feedback", b.feedback}, {"br_velocity", b.velocity},
        {"br_footlock", b.footlock}, {"br_tran_from_v", b.tran_from_v},
        {"br_visual_blend_zone", b.visual_blend_zone}, {"br_jump", b.jump}, {"br_blend", b.blend},
        {"br_floor_collect_p0", b.floor_collect_p0}, {"br_floor_collect_p1", b.floor_collect_p1},
        {"br_floor_fix_p1", b.floor_fix_p1}, {"br_floor_fix_p0", b.floor_fix_p0},
        {"br_override_first_tran", b.override_first_tran}, {"br_override_pc", b.override_pc},
        {"br_mesh_fk", b.mesh_fk}, {"br_reproj", b.reproj}, {"br_vision_updater", b.vision_updater}};
    for (const auto& [key, value] : flags) ASSERT_EQ(value, cmp.flag(key, t)) << key;
    const std::pair<const char*, Net> calls[] = {{"ncalls_rnn2", Net::kRnn2}, {"ncalls_rnn3", Net::kRnn3},
                                                 {"ncalls_rnn4", Net::kRnn4}, {"ncalls_rnn6", Net::kRnn6},
                                                 {"ncalls_rnn7", Net::kRnn7}, {"ncalls_rnn8", Net::kRnn8}};
    for (const auto& [key, net] : calls) ASSERT_EQ(e.net_steps[index(net)], cmp.integer(key, t)) << key;
    ASSERT_EQ(e.floor_samples, cmp.integer("floor_len", t));
    ASSERT_EQ(estimator.floor_samples(), e.floor_samples);
    ASSERT_EQ(estimator.feedback_armed(), cmp.flag("first_reach_after", t));
    if (b.feedback) feedback_frame = t;
  }
  EXPECT_EQ(feedback_frame, seq.npz.at("feedback_frame").scalar());
  std::string line;
  for (const auto& [k, v] : worst.err) {
    char buf[64];
    std::snprintf(buf, sizeof buf, " %s=%.1e", k.c_str(), v);
    line += buf;
  }
  std::printf("[worst %s %s]%s\n", label.c_str(), name.c_str(), line.c_str());
}

const body::BodyModel& reference_body() {
  static const body::BodyModel body = body::BodyModel::load_smpl_npz(testing::reference_body_path());
  return body;
}

TEST(EstimatorReference, MatchesAuthorsOutputsFromTorchCheckpoint) {
  const MethodWeights weights = MethodWeights::load(testing::reference_dir() / "weights.pt");
  for (const auto& name : testing::reference_sequences()) run_sequence(weights, reference_body(), name, "pt");
}

TEST(EstimatorReference, MatchesAuthorsOutputsFromSafetensorsConversion) {
  const io::TensorMap tensors = io::read_torch_state_dict(testing::reference_dir() / "weights.pt");
  const auto path = std::filesystem::temp_directory_path() /
                    ("robustcap_fusion_w64_" + std::to_string(::getpid()) + ".safetensors");
  io::write_safetensors(path, tensors, {{"source", "weights.pt"}});
  const MethodWeights weights = MethodWeights::load(path);
  std::filesystem::remove(path);
  for (const auto& name : testing::reference_sequences())
    run_sequence(weights, reference_body(), name, "safetensors");
}

TEST(EstimatorReference, ResetReproducesTheSequence) {
  // Two sequences through one estimator give the same result as fresh estimators (reset clears
  // every piece of sequence state).
  const MethodWeights weights = MethodWeights::load(testing::reference_dir() / "weights.pt");
  const ReferenceSequence a("seq_c_long_occlusion"), b("seq_a_first_frame");
  Estimator reused(weights, reference_body());
  SensorFrame f;
  FrameOptions fo;
  Estimate e1, e2;
  for (int t = 0; t < 60; ++t) {
    a.frame(t, f, fo);
    ASSERT_TRUE(reused.step(f, fo, e1).ok());
  }
  reused.reset();
  reused.set_gravity(b.gravity);
  Estimator fresh(weights, reference_body());
  fresh.set_gravity(b.gravity);
  for (int t = 0; t < b.frames; ++t) {
    b.frame(t, f, fo);
    ASSERT_TRUE(reused.step(f, fo, e1).ok());
    ASSERT_TRUE(fresh.step(f, fo, e2).ok());
    ASSERT_EQ(e1.p_camera_root, e2.p_camera_root) << "frame " << t;
    for (int j = 0; j < 24; ++j) ASSERT_EQ(e1.local_rotations[j], e2.local_rotations[j]);
  }
}

}  // namespace
}  // namespace robustcap::fusion
