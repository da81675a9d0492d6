// The per-frame algorithm of spec §5.4, step by step. Arithmetic is float32 like the original
// (PyTorch); threshold comparisons are in double on the float32 values, as Python compares a
// tensor's .item() with a float literal.
#include "robustcap/fusion/estimator.h"

#include <algorithm>
#include <cmath>
#include <span>
#include <vector>

#include "robustcap/body/keypoint_normalization.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/math/filled.h"
#include "robustcap/nn/method_constants.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::fusion {
namespace {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;
using Landmarks = std::array<std::array<float, 3>, kNumLandmarks>;

// Network input layouts (spec §3.4): sizes of the blocks inside the input vectors.
using nn::method::kAccFloats;       // 18
using nn::method::kImuFloats;       // 72: [acc, ori]
using nn::method::kJointFloats;     // 69
using nn::method::kLandmarkFloats;  // 99
static_assert(nn::method::kImus == kNumImus && nn::method::kPoseJoints == kNumJoints &&
                  nn::method::kPredictedJoints == kNumBodyJoints && nn::method::kLandmarks == kNumLandmarks,
              "the method's layouts count the body's IMUs, joints and landmarks");
using nn::method::kVelocityScale;                                      // rnn3 predicts m/s divided by 3
constexpr float kFps = static_cast<float>(nn::method::kNetworkFps);  // the networks run at 60 fps
constexpr int kFloorSamples = 11;                          // floor frozen after this many samples
constexpr int kFloorMeanSamples = 6;                       // the floor is the mean of the last 6
constexpr std::array<int, kNumFeet> kFootJoint = {body::index(body::Joint::kLeftFoot),
                                                  body::index(body::Joint::kRightFoot)};

float sigmoid(float x) noexcept { return 1.0f / (1.0f + std::exp(-x)); }

// Spec §4.3 step 3 into rnn4's input. False when the bbox is degenerate (scale 0 or not finite).
bool normalise_landmarks(const Landmarks& k2, std::span<float> out) noexcept {
  static_assert(sizeof(Landmarks) == sizeof(float) * 3 * kNumLandmarks, "landmarks are 99 packed floats");
  const std::span<const float> xyc(k2.front().data(), 3 * kNumLandmarks);
  return body::normalize_keypoints(xyc, out.first(3 * kNumLandmarks));
}

void put_landmarks(const Landmarks& k2, std::span<float> out) noexcept {
  for (int n = 0; n < kNumLandmarks; ++n)
    for (int d = 0; d < 3; ++d) out[3 * n + d] = k2[n][d];
}

void put_joints(const std::array<Vec3f, kNumBodyJoints>& j, std::span<float> out) noexcept {
  for (int n = 0; n < kNumBodyJoints; ++n)
    for (int d = 0; d < 3; ++d) out[3 * n + d] = j[n][d];
}

void get_joints(std::span<const float> in, std::array<Vec3f, kNumBodyJoints>& j) noexcept {
  for (int n = 0; n < kNumBodyJoints; ++n) j[n] = Vec3f(in[3 * n], in[3 * n + 1], in[3 * n + 2]);
}

bool finite3(const float* v, int n) noexcept {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

double mean_confidence(const Landmarks& k2) noexcept {
  double conf_sum = 0;
  for (const auto& p : k2) conf_sum += static_cast<double>(p[2]);
  return conf_sum / kNumLandmarks;
}

double max_contact(const Estimate& e) noexcept { return std::max(e.contact[0], e.contact[1]); }

// Spec §5.4 step 18 on a shifted copy of the landmarks: the exact x/y minimiser at fixed depth,
// then one Gauss-Newton step in z. `t` moves by each part in turn, as in the original.
void reprojection_step(const Landmarks& k2, const std::array<Vec3f, kNumLandmarks>& landmarks_camera, float smooth,
                       Vec3f& t) noexcept {
  float ax = 0, bx = 0, by = 0;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const Vec3f& m = landmarks_camera[n];
    const float p = k2[n][2], z2 = m.z() * m.z();
    ax += p / z2;
    bx += p * (-m.x() / z2 + k2[n][0] / m.z());
    by += p * (-m.y() / z2 + k2[n][1] / m.z());
  }
  ax += smooth;
  const Vec3f dxy(bx / ax, by / ax, 0.0f);
  t += dxy;
  float az = 0, bz = 0;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const Vec3f m = landmarks_camera[n] + dxy;
    const float p = k2[n][2], z2 = m.z() * m.z();
    az += p * (m.x() * m.x() + m.y() * m.y()) / (z2 * z2);
    bz += p * ((m.x() / m.z() - k2[n][0]) * m.x() / z2 + (m.y() / m.z() - k2[n][1]) * m.y() / z2);
  }
  az += smooth;
  t += Vec3f(0.0f, 0.0f, bz / az);
}

// What every phase of one frame reads: the shared model, the options, the frame and the two
// quantities of step 1 (c and R). Built on the stack by step(); references only.
struct FrameContext {
  const MethodWeights& weights;
  const body::BodyModel& body;
  const EstimatorOptions& options;
  const Vec3f& camera_gravity;
  const SensorFrame& frame;
  const FrameOptions& frame_options;
  double c;                   // mean landmark confidence (step 1)
  const Mat3f& R;             // camera_R_root = the pelvis IMU's bone (step 1)
  Mat3f Rt;                   // root_R_camera
};

// Step 13, run only when vision is trusted (c >= conf_hi): jump to or lerp toward p_c.
void blend_toward_visual_root(const FrameContext& f, Estimate& e, Vec3f& t) noexcept {
  const EstimatorOptions& o = f.options;
  e.branches.visual_blend_zone = true;
  const double k = std::min(1.0, (f.c - o.conf_lo) / (o.conf_hi - o.conf_lo));
  if (static_cast<double>((e.visual_root_camera - t).norm()) > o.distance_threshold_m || o.translation_filter > 1) {
    e.branches.jump = true;
    t = e.visual_root_camera;
  } else {
    e.branches.blend = true;
    const double w = o.translation_filter * k;
    t = t * static_cast<float>(1.0 - w) + e.visual_root_camera * static_cast<float>(w);
  }
}

// Step 15: the known root, or on a first frame the visual one.
void override_first_frame_root(const FrameContext& f, Estimate& e, Vec3f& t) noexcept {
  if (f.frame_options.first_tran) {
    t = *f.frame_options.first_tran;
    e.branches.override_first_tran = true;
  } else if (f.frame_options.first_frame) {
    t = e.visual_root_camera;
    e.branches.override_pc = true;
  }
}

}  // namespace

struct Estimator::State {
  explicit State(const MethodWeights& w) {
    nets.reserve(kNumNets);
    for (int i = 0; i < kNumNets; ++i) nets.emplace_back(w.net(static_cast<Net>(i)));
  }

  // The phases of one frame (spec §5.4), in the order step() runs them. Each reads the scratch
  // the previous ones left and writes its results into `e`; none allocates.
  void fill_imu_blocks(const FrameContext& f) noexcept;                          // step 2
  void run_visual_joints(const FrameContext& f, Estimate& e) noexcept;           // step 5
  void run_visual_root(const FrameContext& f, Estimate& e) noexcept;             // rnn6, steps 5, 6
  void run_inertial(const FrameContext& f, Estimate& e) noexcept;                // steps 3, 4
  void fuse_joints(const FrameContext& f, Estimate& e) noexcept;                 // step 6
  void predict_pose(const FrameContext& f, Estimate& e) noexcept;                // steps 7, 8
  void feed_back_into_rnn2(const FrameContext& f, Estimate& e) noexcept;         // step 10
  Vec3f integrate_root(const FrameContext& f, Estimate& e) noexcept;             // steps 11, 12
  void correct_floor(const FrameContext& f, Estimate& e, Vec3f& t) noexcept;     // step 14
  void compute_synthetic_landmarks(const FrameContext& f, Estimate& e, const Vec3f& t) noexcept;  // step 17
  void run_vision_updater(const FrameContext& f, Estimate& e) noexcept;          // step 19

  // One step of network n on the first in_size floats of `input`, into `output`.
  void run(const FrameContext& f, Net n, int in_size, Estimate& e) noexcept {
    nn::step(f.weights.net(n), nets[index(n)], std::span<const float>(input.data(), in_size),
             std::span<float>(output.data(), net_output_size(n)));
    ++e.net_steps[index(n)];
  }
  void put_imu(const std::array<float, kImuFloats>& imu) noexcept { std::copy(imu.begin(), imu.end(), input.begin()); }
  std::span<float> input_block(int offset, int size) noexcept { return std::span<float>(input).subspan(offset, size); }

  // Sequence state (spec §5.2).
  std::vector<nn::RecurrentState> nets;  // by Net index
  bool has_last_foot_offsets = false;
  std::array<Vec3f, kNumFeet> last_foot_offsets = math::zero_vectors<kNumFeet>();
  bool has_last_tran = false;
  Vec3f last_tran = Vec3f::Zero();
  std::array<Vec3f, kFloorSamples> floor = math::zero_vectors<kFloorSamples>();
  int floor_len = 0;
  bool first_reach = true;
  // Live mode, kept across reset() like the original's class-level counter.
  int update_vision_count = 0;
  std::array<Vec3f, kNumLandmarks> cached_landmarks = math::zero_vectors<kNumLandmarks>();
  std::array<Vec3f, kNumJoints> cached_joints = math::zero_vectors<kNumJoints>();

  // Scratch, sized once.
  std::array<float, kImuFloats> imu_root{};    // [a^r, o^r]
  std::array<float, kImuFloats> imu_camera{};  // [a^c, o^c]
  std::array<float, nn::method::kLargestInput> input{};    // the largest net input (rnn6)
  std::array<float, nn::method::kLargestOutput> output{};  // the largest net output (rnn7)
  std::array<Vec3f, kNumBodyJoints> visual_joints_root = math::zero_vectors<kNumBodyJoints>();
  std::array<Mat3f, kNumJoints> root_G = math::identity_matrices<kNumJoints>();      // rnn7 globals, root frame
  std::array<Mat3f, kNumJoints> global = math::identity_matrices<kNumJoints>();      // mesh FK globals, camera frame
  std::array<Vec3f, kNumJoints> bone_joints = math::zero_vectors<kNumJoints>();
  Landmarks synthetic{};
};

Estimator::Estimator(const MethodWeights& weights, const body::BodyModel& body, EstimatorOptions options)
    : weights_(&weights), body_(&body), options_(options), camera_gravity_(options.camera_gravity) {
  options_.validate();
  state_ = std::make_unique<State>(weights);
}

Estimator::~Estimator() = default;
Estimator::Estimator(Estimator&&) noexcept = default;
Estimator& Estimator::operator=(Estimator&&) noexcept = default;

void Estimator::reset() noexcept {
  State& s = *state_;
  for (auto& n : s.nets) n.reset();
  s.has_last_foot_offsets = false;
  s.has_last_tran = false;
  s.floor_len = 0;
  s.first_reach = true;
}

int Estimator::floor_samples() const noexcept { return state_->floor_len; }
bool Estimator::feedback_armed() const noexcept { return state_->first_reach; }

Status Estimator::validate_frame(const SensorFrame& frame, const FrameOptions& frame_options) noexcept {
  if (Status s = check_sensor_frame(frame); !s.ok()) return s;
  if (frame_options.first_tran && !finite3(frame_options.first_tran->data(), 3))
    return Status::failure(ErrorKind::kValue, "first_tran: expected finite values, got a NaN or inf");
  return {};
}

void Estimator::State::fill_imu_blocks(const FrameContext& f) noexcept {
  for (int i = 0; i < kNumImus; ++i) {
    const Vec3f a_root = f.Rt * f.frame.acc_camera[i];
    const Mat3f o_root = f.Rt * f.frame.camera_R_bone[i];
    for (int d = 0; d < 3; ++d) {
      imu_root[3 * i + d] = a_root[d];
      imu_camera[3 * i + d] = f.frame.acc_camera[i][d];
    }
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 3; ++col) {
        imu_root[kAccFloats + 9 * i + 3 * r + col] = o_root(r, col);
        imu_camera[kAccFloats + 9 * i + 3 * r + col] = f.frame.camera_R_bone[i](r, col);
      }
  }
}

// Expects the normalised landmarks in the input buffer (step() put them there).
void Estimator::State::run_visual_joints(const FrameContext& f, Estimate& e) noexcept {
  e.branches.visual = true;
  put_imu(imu_camera);
  run(f, Net::kRnn4, net_input_size(Net::kRnn4), e);
  get_joints(output, e.visual_joints_camera);
  for (int n = 0; n < kNumBodyJoints; ++n) visual_joints_root[n] = f.Rt * e.visual_joints_camera[n];
}

// rnn6 on real data: [a^c, o^c, raw landmarks, rnn4 joints] -> p_c.
void Estimator::State::run_visual_root(const FrameContext& f, Estimate& e) noexcept {
  put_imu(imu_camera);
  put_landmarks(f.frame.kp2d, input_block(kImuFloats, kLandmarkFloats));
  put_joints(e.visual_joints_camera, input_block(kImuFloats + kLandmarkFloats, kJointFloats));
  run(f, Net::kRnn6, net_input_size(Net::kRnn6), e);
  e.visual_root_camera = Vec3f(output[0], output[1], output[2]);
  e.has_visual_root = true;
}

void Estimator::State::run_inertial(const FrameContext& f, Estimate& e) noexcept {
  // Step 3: rnn2 (inertial joints, root frame).
  put_imu(imu_root);
  run(f, Net::kRnn2, net_input_size(Net::kRnn2), e);
  get_joints(output, e.inertial_joints_root);
  // Step 4: rnn3 (root velocity / 3, root frame).
  put_joints(e.inertial_joints_root, input_block(kImuFloats, kJointFloats));
  run(f, Net::kRnn3, net_input_size(Net::kRnn3), e);
  e.root_velocity_div3_root = Vec3f(output[0], output[1], output[2]);
}

// Includes the extra first-frame rnn6 step of step 5, which comes before the fusion's own.
void Estimator::State::fuse_joints(const FrameContext& f, Estimate& e) noexcept {
  const EstimatorOptions& o = f.options;
  if (e.branches.visual && f.frame_options.first_frame) {
    e.branches.rnn6_first_frame = true;
    run_visual_root(f, e);
  }
  if (f.c >= o.conf_hi) {
    e.branches.high = true;
    e.fused_joints_root = visual_joints_root;
    run_visual_root(f, e);
  } else if (f.c > o.conf_lo) {
    e.branches.lerp = true;
    e.visual_weight = (f.c - o.conf_lo) / (o.conf_hi - o.conf_lo);
    const float w_inertial = static_cast<float>(1.0 - e.visual_weight), w_visual = static_cast<float>(e.visual_weight);
    for (int n = 0; n < kNumBodyJoints; ++n) e.fused_joints_root[n] = e.inertial_joints_root[n] * w_inertial + visual_joints_root[n] * w_visual;
    run_visual_root(f, e);
  } else {
    e.branches.low = true;
    e.fused_joints_root = e.inertial_joints_root;
  }
}

void Estimator::State::predict_pose(const FrameContext& f, Estimate& e) noexcept {
  // Step 7: rnn7 (6D global rotations, root frame) and rnn8 (contact).
  put_imu(imu_root);
  put_joints(e.fused_joints_root, input_block(kImuFloats, kJointFloats));
  run(f, Net::kRnn7, net_input_size(Net::kRnn7), e);
  std::copy_n(output.begin(), e.global_6d_root.size(), e.global_6d_root.begin());
  run(f, Net::kRnn8, net_input_size(Net::kRnn8), e);
  for (int k = 0; k < kNumFeet; ++k) e.contact[k] = sigmoid(output[k]);

  // Step 8: root-frame globals -> locals, then L_0 := R.
  for (int j = 0; j < kNumJoints; ++j) {
    math::Vec6f r6d;
    for (int d = 0; d < 6; ++d) r6d[d] = e.global_6d_root[6 * j + d];
    root_G[j] = math::r6d_to_matrix<float>(r6d);
  }
  body::inverse_kinematics_rotations(root_G, e.local_rotations);
  e.local_rotations[0] = f.R;
}

// One-time feedback of the fused joints into rnn2's state (overwrites this frame's).
void Estimator::State::feed_back_into_rnn2(const FrameContext& f, Estimate& e) noexcept {
  if (f.c >= f.options.conf_hi && f.options.use_imu_updater && first_reach) {
    first_reach = false;
    put_joints(e.fused_joints_root, input_block(0, kJointFloats));
    nn::set_state_from_init_net(f.weights.net(Net::kRnn2), nets[index(Net::kRnn2)],
                                std::span<const float>(input.data(), kJointFloats));
    e.branches.feedback = true;
  }
}

// Returns the root after the displacement, t of step 12.
Vec3f Estimator::State::integrate_root(const FrameContext& f, Estimate& e) noexcept {
  // Step 11: feet from the bone FK of the root-frame globals, rotated into the camera frame.
  body::bone_forward_kinematics(f.body, root_G, bone_joints);
  for (int k = 0; k < kNumFeet; ++k) e.foot_offsets_camera[k] = f.R * bone_joints[kFootJoint[k]];

  // Step 12: root displacement from velocity or from the supporting foot.
  if (max_contact(e) < f.options.contact_threshold || !has_last_foot_offsets) {
    e.branches.velocity = true;
    e.root_displacement_camera = (f.R * e.root_velocity_div3_root) * kVelocityScale / kFps;
  } else {
    e.branches.footlock = true;
    const int support = e.contact[1] > e.contact[0] ? 1 : 0;  // argmax, ties -> left
    e.root_displacement_camera = last_foot_offsets[support] - e.foot_offsets_camera[support];
  }
  Vec3f t;
  if (has_last_tran) {
    t = last_tran + e.root_displacement_camera;
  } else {
    e.branches.tran_from_v = true;
    t = e.root_displacement_camera;
  }
  return t;
}

// Projections on gravity are vectors; the lower foot has the larger one.
void Estimator::State::correct_floor(const FrameContext& f, Estimate& e, Vec3f& t) noexcept {
  const EstimatorOptions& o = f.options;
  const FrameOptions& fo = f.frame_options;
  const Vec3f& g = f.camera_gravity;
  const double contact = max_contact(e);
  auto project = [&](int k) -> Vec3f { return (e.foot_offsets_camera[k] + t).dot(g) * g; };
  if (floor_len < kFloorSamples && !fo.first_frame && !fo.first_tran && contact > o.contact_threshold &&
      f.c >= o.conf_hi) {
    const Vec3f q0 = project(0), q1 = project(1);
    if (q0.norm() < q1.norm()) {
      floor[floor_len++] = q1;
      e.branches.floor_collect_p1 = true;
    } else {
      floor[floor_len++] = q0;
      e.branches.floor_collect_p0 = true;
    }
  }
  if (floor_len >= kFloorSamples && contact > o.contact_threshold) {
    const Vec3f q0 = project(0), q1 = project(1);
    Vec3f mean = Vec3f::Zero();
    for (int i = kFloorSamples - kFloorMeanSamples; i < kFloorSamples; ++i) mean += floor[i];
    mean /= static_cast<float>(kFloorMeanSamples);
    // The else-if is the original's: foot 0 is tried when foot 1 is lower but out of tolerance.
    if (q0.norm() < q1.norm() && static_cast<double>((mean - q1).norm()) < o.height_tolerance_m) {
      t += mean - q1;
      e.branches.floor_fix_p1 = true;
    } else if (static_cast<double>((mean - q0).norm()) < o.height_tolerance_m) {
      t += mean - q0;
      e.branches.floor_fix_p0 = true;
    }
  }
}

// FK of (L, t) and the 33 landmark sites (only those sites are skinned, not the whole mesh); in
// live mode recomputed every live_update_frequency + 1 frames and cached in between.
void Estimator::State::compute_synthetic_landmarks(const FrameContext& f, Estimate& e, const Vec3f& t) noexcept {
  const EstimatorOptions& o = f.options;
  auto compute = [&] {
    body::forward_kinematics(f.body, e.local_rotations, t, global, e.synthetic_joints_camera);
    body::landmark_positions(f.body, global, e.synthetic_joints_camera, e.synthetic_landmarks_camera);
    e.branches.mesh_fk = true;
  };
  if (!o.live) {
    compute();
  } else if (update_vision_count == 0) {
    compute();
    cached_landmarks = e.synthetic_landmarks_camera;
    cached_joints = e.synthetic_joints_camera;
    update_vision_count = o.live_update_frequency;
  } else {
    e.synthetic_landmarks_camera = cached_landmarks;
    e.synthetic_joints_camera = cached_joints;
    --update_vision_count;
  }
}

// rnn6 before rnn4 on the synthetic landmarks, confidence 1; outputs discarded except for the
// record of rnn4's.
void Estimator::State::run_vision_updater(const FrameContext& f, Estimate& e) noexcept {
  e.branches.vision_updater = true;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const Vec3f& m = e.synthetic_landmarks_camera[n];
    synthetic[n] = {m.x() / m.z(), m.y() / m.z(), 1.0f};
  }
  put_imu(imu_camera);
  put_landmarks(synthetic, input_block(kImuFloats, kLandmarkFloats));
  for (int n = 0; n < kNumBodyJoints; ++n)
    for (int d = 0; d < 3; ++d) input[kImuFloats + kLandmarkFloats + 3 * n + d] = e.synthetic_joints_camera[n + 1][d] - e.synthetic_joints_camera[0][d];
  run(f, Net::kRnn6, net_input_size(Net::kRnn6), e);
  // A synthetic bbox cannot be degenerate unless the body collapsed to a point; then rnn4 keeps
  // its state rather than swallowing inf.
  if (normalise_landmarks(synthetic, input_block(kImuFloats, kLandmarkFloats))) {
    run(f, Net::kRnn4, net_input_size(Net::kRnn4), e);
    get_joints(output, e.updater_visual_joints_camera);
  }
}

Status Estimator::step(const SensorFrame& frame, const FrameOptions& fo, Estimate& out) noexcept {
  if (Status v = validate_frame(frame, fo); !v.ok()) return v;
  State& s = *state_;
  const EstimatorOptions& o = options_;

  // Step 1: c as the float64 mean of the float32 confidences; R = camera_R_root.
  const Mat3f& R = frame.camera_R_bone[body::kRootImu];
  const FrameContext f{*weights_, *body_, o, camera_gravity_, frame, fo, mean_confidence(frame.kp2d), R, R.transpose()};
  const bool visual = f.c > o.conf_lo || fo.first_frame;
  // The only input that makes the visual branch ill-defined: a degenerate bbox (rnn4 would see inf).
  // Checked before any state changes; the normalised landmarks stay in the input buffer for step 5.
  if (visual && !normalise_landmarks(frame.kp2d, s.input_block(kImuFloats, kLandmarkFloats)))
    return Status::failure(ErrorKind::kValue,
                           "kp2d: expected landmarks spanning a non-empty box for the visual branch, got a "
                           "bbox scale of 0 (all 33 points coincide)");

  Estimate& e = out;
  e.branches = Branches{};
  e.net_steps.fill(0);
  e.confidence = f.c;
  e.has_visual_root = false;
  e.visual_weight = 0;

  // Step 2: root-frame and camera-frame IMU blocks.
  s.fill_imu_blocks(f);
  // Step 5 first: the spec's order (rnn2, rnn3, then rnn4) does not matter, each net has its own
  // state and rnn4 reads no rnn2/rnn3 output.
  if (visual) s.run_visual_joints(f, e);
  s.run_inertial(f, e);  // steps 3, 4
  s.fuse_joints(f, e);   // step 6
  s.predict_pose(f, e);  // steps 7, 8
  s.feed_back_into_rnn2(f, e);  // step 10

  Vec3f t = s.integrate_root(f, e);  // steps 11, 12
  e.root_after_displacement = t;
  if (f.c >= o.conf_hi) blend_toward_visual_root(f, e, t);  // step 13
  e.root_after_blend = t;
  if (o.use_flat_floor) s.correct_floor(f, e, t);  // step 14
  e.root_after_floor = t;
  override_first_frame_root(f, e, t);  // step 15
  e.root_after_override = t;
  // Step 16.
  s.last_foot_offsets = e.foot_offsets_camera;
  s.has_last_foot_offsets = true;

  if (o.use_reprojection || o.use_vision_updater) s.compute_synthetic_landmarks(f, e, t);  // step 17
  if (o.use_reprojection && f.c > o.conf_lo) {  // step 18
    e.branches.reproj = true;
    reprojection_step(frame.kp2d, e.synthetic_landmarks_camera, static_cast<float>(o.reprojection_smooth), t);
  }
  e.root_after_reprojection = t;
  // Step 19: keeps rnn4 and rnn6 warm while vision is unusable.
  if (o.use_vision_updater && f.c <= o.conf_lo && (!o.live || s.update_vision_count == o.live_update_frequency))
    s.run_vision_updater(f, e);

  // Step 20.
  s.last_tran = t;
  s.has_last_tran = true;
  e.p_camera_root = t;
  e.floor_samples = s.floor_len;
  return {};
}

}  // namespace robustcap::fusion
