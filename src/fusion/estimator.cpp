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
#include "estimator_state.h"

namespace robustcap::fusion {
namespace {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;
using detail::FrameContext;
using detail::kFloorSamples;
using detail::Landmarks;
using State = detail::EstimatorState;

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
  s.pending.fill(false);  // they would only have moved states that are reset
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

Status Estimator::step(const SensorFrame& frame, const FrameOptions& fo, Estimate& out) noexcept {
  State& s = *state_;
  s.run_pending(*weights_);  // the vision updater a batch deferred
  if (Status v = s.begin_frame(*weights_, *body_, options_, camera_gravity_, frame, fo, out); !v.ok()) return v;
  for (int round = 0; round < detail::kFrameRounds; ++round) {
    for (int i = 0; i < kNumNets; ++i) {
      const auto n = static_cast<Net>(i);
      if (s.wanted(n)) nn::step(weights_->net(n), s.nets[i], s.call_input(n), s.call_output(n));
    }
    s.end_round(round);
  }
  return {};
}

namespace detail {

void EstimatorState::fill_imu_blocks(const FrameContext& f) noexcept {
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

Status EstimatorState::begin_frame(const MethodWeights& weights, const body::BodyModel& body,
                                   const EstimatorOptions& o, const Vec3f& camera_gravity, const SensorFrame& frame,
                                   const FrameOptions& fo, Estimate& e) noexcept {
  calls.fill(false);
  if (Status v = Estimator::validate_frame(frame, fo); !v.ok()) return v;
  // Step 1: c as the float64 mean of the float32 confidences; R = camera_R_root.
  const Mat3f& R = frame.camera_R_bone[body::kRootImu];
  const double c = mean_confidence(frame.kp2d);
  const bool visual = c > o.conf_lo || fo.first_frame;
  // The only input that makes the visual branch ill-defined: a degenerate bbox (rnn4 would see inf).
  // Checked before any state changes; the normalised landmarks go straight into rnn4's input.
  if (visual && !normalise_landmarks(frame.kp2d, input_block(Net::kRnn4, kImuFloats, kLandmarkFloats)))
    return Status::failure(ErrorKind::kValue,
                           "kp2d: expected landmarks spanning a non-empty box for the visual branch, got a "
                           "bbox scale of 0 (all 33 points coincide)");
  const FrameContext& f = frame_context.emplace(FrameContext{weights, body, o, camera_gravity, frame, fo, c, R, R.transpose()});
  frame_visual = visual;
  estimate = &e;
  e.branches = Branches{};
  e.net_steps.fill(0);
  e.confidence = f.c;
  e.has_visual_root = false;
  e.visual_weight = 0;

  // Step 2: root-frame and camera-frame IMU blocks.
  fill_imu_blocks(f);
  // Round 0: rnn4 (step 5) beside rnn2 (step 3): the spec's order (rnn2, rnn3, then rnn4) does not
  // matter, each net has its own state and rnn4 reads no rnn2/rnn3 output.
  if (visual) {
    e.branches.visual = true;
    std::copy(imu_camera.begin(), imu_camera.end(), net_input[index(Net::kRnn4)].begin());
    want(Net::kRnn4);
  }
  std::copy(imu_root.begin(), imu_root.end(), net_input[index(Net::kRnn2)].begin());
  want(Net::kRnn2);
  return {};
}

void EstimatorState::run_pending(const MethodWeights& weights) noexcept {
  for (const Net n : {Net::kRnn6, Net::kRnn4}) {
    if (!pending[index(n)]) continue;
    nn::step(weights.net(n), nets[index(n)], std::span<const float>(pending_input[index(n)].data(), net_input_size(n)),
             std::span<float>(pending_output.data(), net_output_size(n)));
    pending[index(n)] = false;
  }
}

void EstimatorState::end_round(int round) noexcept {
  if (!frame_context) return;  // finished early: the updater's steps are pending
  const FrameContext& f = *frame_context;
  Estimate& e = *estimate;
  switch (round) {
    case 0:
      read_inertial_and_visual_joints(f, e);
      calls.fill(false);
      // Step 4's input: rnn3 on [a^r, o^r, rnn2 joints].
      std::copy(imu_root.begin(), imu_root.end(), net_input[index(Net::kRnn3)].begin());
      put_joints(e.inertial_joints_root, input_block(Net::kRnn3, kImuFloats, kJointFloats));
      want(Net::kRnn3);
      fuse_joints(f, e);
      // Step 7's inputs: rnn7 and rnn8 both on [a^r, o^r, fused joints].
      for (const Net n : {Net::kRnn7, Net::kRnn8}) {
        std::copy(imu_root.begin(), imu_root.end(), net_input[index(n)].begin());
        put_joints(e.fused_joints_root, input_block(n, kImuFloats, kJointFloats));
        want(n);
      }
      break;
    case 1:
      read_pose(f, e);
      if (ran(Net::kRnn6, e)) read_visual_root(e);
      calls.fill(false);
      // The first frame's second rnn6 step, on the same input.
      if (rnn6_steps_left > 0) want(Net::kRnn6);
      break;
    case 2:
      if (ran(Net::kRnn6, e)) read_visual_root(e);
      calls.fill(false);
      root_and_updater(f, e);
      if (defer_vision_updater && (wanted(Net::kRnn6) || wanted(Net::kRnn4))) {
        // Counted in this frame's net_steps like the steps they are; run with a later round.
        for (const Net n : {Net::kRnn6, Net::kRnn4}) {
          if (!wanted(n)) continue;
          pending[index(n)] = true;
          std::copy_n(net_input[index(n)].begin(), net_input_size(n), pending_input[index(n)].begin());
          ++e.net_steps[index(n)];
        }
        calls.fill(false);
        finish_frame(e);
      }
      break;
    default:
      // The vision updater: rnn6's output is discarded, rnn4's recorded.
      (void)ran(Net::kRnn6, e);
      if (ran(Net::kRnn4, e)) get_joints(output_of(Net::kRnn4), e.updater_visual_joints_camera);
      calls.fill(false);
      finish_frame(e);
      break;
  }
}

void EstimatorState::read_inertial_and_visual_joints(const FrameContext& f, Estimate& e) noexcept {
  if (ran(Net::kRnn4, e)) {
    get_joints(output_of(Net::kRnn4), e.visual_joints_camera);
    for (int n = 0; n < kNumBodyJoints; ++n) visual_joints_root[n] = f.Rt * e.visual_joints_camera[n];
  }
  // Step 3: rnn2 (inertial joints, root frame).
  if (ran(Net::kRnn2, e)) get_joints(output_of(Net::kRnn2), e.inertial_joints_root);
}

// Step 6, and how many rnn6 steps on real data this frame takes: the extra first-frame step of
// step 5 and the fusion's own, both on [a^c, o^c, raw landmarks, rnn4 joints].
void EstimatorState::fuse_joints(const FrameContext& f, Estimate& e) noexcept {
  const EstimatorOptions& o = f.options;
  rnn6_steps_left = 0;
  if (e.branches.visual && f.frame_options.first_frame) {
    e.branches.rnn6_first_frame = true;
    ++rnn6_steps_left;
  }
  if (f.c >= o.conf_hi) {
    e.branches.high = true;
    e.fused_joints_root = visual_joints_root;
    ++rnn6_steps_left;
  } else if (f.c > o.conf_lo) {
    e.branches.lerp = true;
    e.visual_weight = (f.c - o.conf_lo) / (o.conf_hi - o.conf_lo);
    const float w_inertial = static_cast<float>(1.0 - e.visual_weight), w_visual = static_cast<float>(e.visual_weight);
    for (int n = 0; n < kNumBodyJoints; ++n) e.fused_joints_root[n] = e.inertial_joints_root[n] * w_inertial + visual_joints_root[n] * w_visual;
    ++rnn6_steps_left;
  } else {
    e.branches.low = true;
    e.fused_joints_root = e.inertial_joints_root;
  }
  if (rnn6_steps_left > 0) {
    std::copy(imu_camera.begin(), imu_camera.end(), net_input[index(Net::kRnn6)].begin());
    put_landmarks(f.frame.kp2d, input_block(Net::kRnn6, kImuFloats, kLandmarkFloats));
    put_joints(e.visual_joints_camera, input_block(Net::kRnn6, kImuFloats + kLandmarkFloats, kJointFloats));
    want(Net::kRnn6);
  }
}

// rnn6 on real data -> p_c.
void EstimatorState::read_visual_root(Estimate& e) noexcept {
  const std::span<const float> out = output_of(Net::kRnn6);
  e.visual_root_camera = Vec3f(out[0], out[1], out[2]);
  e.has_visual_root = true;
  --rnn6_steps_left;
}

void EstimatorState::read_pose(const FrameContext& f, Estimate& e) noexcept {
  // Step 4: rnn3 (root velocity / 3, root frame).
  if (ran(Net::kRnn3, e)) {
    const std::span<const float> v = output_of(Net::kRnn3);
    e.root_velocity_div3_root = Vec3f(v[0], v[1], v[2]);
  }
  // Step 7: rnn7 (6D global rotations, root frame) and rnn8 (contact).
  if (ran(Net::kRnn7, e)) std::copy_n(output_of(Net::kRnn7).begin(), e.global_6d_root.size(), e.global_6d_root.begin());
  if (ran(Net::kRnn8, e))
    for (int k = 0; k < kNumFeet; ++k) e.contact[k] = sigmoid(output_of(Net::kRnn8)[k]);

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
void EstimatorState::feed_back_into_rnn2(const FrameContext& f, Estimate& e) noexcept {
  if (f.c >= f.options.conf_hi && f.options.use_imu_updater && first_reach) {
    first_reach = false;
    put_joints(e.fused_joints_root, init_input);
    nn::set_state_from_init_net(f.weights.net(Net::kRnn2), nets[index(Net::kRnn2)], init_input);
    e.branches.feedback = true;
  }
}

// Returns the root after the displacement, t of step 12.
Vec3f EstimatorState::integrate_root(const FrameContext& f, Estimate& e) noexcept {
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
void EstimatorState::correct_floor(const FrameContext& f, Estimate& e, Vec3f& t) noexcept {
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
void EstimatorState::compute_synthetic_landmarks(const FrameContext& f, Estimate& e, const Vec3f& t) noexcept {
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

// The inputs of step 19: rnn6 on the synthetic landmarks (confidence 1) and the synthetic joints,
// then rnn4 on the normalised synthetic landmarks.
void EstimatorState::prepare_vision_updater(Estimate& e) noexcept {
  e.branches.vision_updater = true;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const Vec3f& m = e.synthetic_landmarks_camera[n];
    synthetic[n] = {m.x() / m.z(), m.y() / m.z(), 1.0f};
  }
  std::copy(imu_camera.begin(), imu_camera.end(), net_input[index(Net::kRnn6)].begin());
  put_landmarks(synthetic, input_block(Net::kRnn6, kImuFloats, kLandmarkFloats));
  float* joints = net_input[index(Net::kRnn6)].data() + kImuFloats + kLandmarkFloats;
  for (int n = 0; n < kNumBodyJoints; ++n)
    for (int d = 0; d < 3; ++d) joints[3 * n + d] = e.synthetic_joints_camera[n + 1][d] - e.synthetic_joints_camera[0][d];
  want(Net::kRnn6);
  // A synthetic bbox cannot be degenerate unless the body collapsed to a point; then rnn4 keeps
  // its state rather than swallowing inf.
  if (normalise_landmarks(synthetic, input_block(Net::kRnn4, kImuFloats, kLandmarkFloats))) {
    std::copy(imu_camera.begin(), imu_camera.end(), net_input[index(Net::kRnn4)].begin());
    want(Net::kRnn4);
  }
}

// Everything between the pose and the vision updater's network steps: steps 10-18, then the
// updater's inputs (step 19) when it runs.
void EstimatorState::root_and_updater(const FrameContext& f, Estimate& e) noexcept {
  const EstimatorOptions& o = f.options;
  feed_back_into_rnn2(f, e);  // step 10

  Vec3f t = integrate_root(f, e);  // steps 11, 12
  e.root_after_displacement = t;
  if (f.c >= o.conf_hi) blend_toward_visual_root(f, e, t);  // step 13
  e.root_after_blend = t;
  if (o.use_flat_floor) correct_floor(f, e, t);  // step 14
  e.root_after_floor = t;
  override_first_frame_root(f, e, t);  // step 15
  e.root_after_override = t;
  // Step 16.
  last_foot_offsets = e.foot_offsets_camera;
  has_last_foot_offsets = true;

  if (o.use_reprojection || o.use_vision_updater) compute_synthetic_landmarks(f, e, t);  // step 17
  if (o.use_reprojection && f.c > o.conf_lo) {  // step 18
    e.branches.reproj = true;
    reprojection_step(f.frame.kp2d, e.synthetic_landmarks_camera, static_cast<float>(o.reprojection_smooth), t);
  }
  e.root_after_reprojection = t;
  root = t;
  // Step 19: keeps rnn4 and rnn6 warm while vision is unusable.
  if (o.use_vision_updater && f.c <= o.conf_lo && (!o.live || update_vision_count == o.live_update_frequency))
    prepare_vision_updater(e);
}

// Step 20.
void EstimatorState::finish_frame(Estimate& e) noexcept {
  last_tran = root;
  has_last_tran = true;
  e.p_camera_root = root;
  e.floor_samples = floor_len;
  frame_context.reset();
  estimate = nullptr;
}

}  // namespace detail
}  // namespace robustcap::fusion
