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
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::fusion {
namespace {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;
using Landmarks = std::array<std::array<float, 3>, kNumLandmarks>;

// Network input layouts (spec §3.4): offsets of the blocks inside the input vectors.
constexpr int kAccFloats = kNumImus * 3;                   // 18
constexpr int kOriFloats = kNumImus * 9;                   // 54
constexpr int kImuFloats = kAccFloats + kOriFloats;        // 72: [acc, ori]
constexpr int kJointFloats = kNumBodyJoints * 3;           // 69
constexpr int kLandmarkFloats = kNumLandmarks * 3;         // 99
constexpr int kVelocityScale = 3;                          // rnn3 predicts m/s divided by 3
constexpr float kFps = 60.0f;                              // the networks run at 60 fps
constexpr int kFloorSamples = 11;                          // floor frozen after this many samples
constexpr int kFloorMeanSamples = 6;                       // the floor is the mean of the last 6
constexpr std::array<int, kNumFeet> kFootJoint = {body::index(body::Joint::kLeftFoot),
                                                  body::index(body::Joint::kRightFoot)};
constexpr float kRotationTolerance = 1e-3f;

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

}  // namespace

struct Estimator::State {
  explicit State(const MethodWeights& w) {
    nets.reserve(kNumNets);
    for (int i = 0; i < kNumNets; ++i) nets.emplace_back(w.net(static_cast<Net>(i)));
  }

  // Sequence state (spec §5.2).
  std::vector<nn::RecurrentState> nets;  // by Net index
  bool has_last_pfoot = false;
  std::array<Vec3f, kNumFeet> last_pfoot = math::zero_vectors<kNumFeet>();
  bool has_last_tran = false;
  Vec3f last_tran = Vec3f::Zero();
  std::array<Vec3f, kFloorSamples> floor = math::zero_vectors<kFloorSamples>();
  int floor_len = 0;
  bool first_reach = true;
  // Live mode, kept across reset() like the original's class-level counter.
  int update_vision_count = 0;
  std::array<Vec3f, kNumLandmarks> cached_m33 = math::zero_vectors<kNumLandmarks>();
  std::array<Vec3f, kNumJoints> cached_jw = math::zero_vectors<kNumJoints>();

  // Scratch, sized once.
  std::array<float, kImuFloats> imu_root{};    // [a^r, o^r]
  std::array<float, kImuFloats> imu_camera{};  // [a^c, o^c]
  std::array<float, 240> input{};              // the largest net input (rnn6)
  std::array<float, 144> output{};             // the largest net output (rnn7)
  std::array<Vec3f, kNumBodyJoints> j3dr_v = math::zero_vectors<kNumBodyJoints>();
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
  s.has_last_pfoot = false;
  s.has_last_tran = false;
  s.floor_len = 0;
  s.first_reach = true;
}

int Estimator::floor_samples() const noexcept { return state_->floor_len; }
bool Estimator::feedback_armed() const noexcept { return state_->first_reach; }

Status Estimator::validate_frame(const SensorFrame& frame, const FrameOptions& frame_options) noexcept {
  for (int n = 0; n < kNumLandmarks; ++n) {
    for (int d = 0; d < 3; ++d) {
      if (!std::isfinite(frame.kp2d[n][d]))
        return Status::failure(ErrorKind::kValue, "kp2d[%d][%d]: expected a finite value, got %g", n, d,
                               static_cast<double>(frame.kp2d[n][d]));
    }
    const float conf = frame.kp2d[n][2];
    if (conf < 0.0f || conf > 1.0f)
      return Status::failure(ErrorKind::kValue, "kp2d[%d][2]: expected a confidence in [0,1], got %g", n,
                             static_cast<double>(conf));
  }
  for (int i = 0; i < kNumImus; ++i) {
    if (!finite3(frame.acc_camera[i].data(), 3))
      return Status::failure(ErrorKind::kValue, "acc_camera[%d]: expected finite values, got (%g, %g, %g)", i,
                             double(frame.acc_camera[i][0]), double(frame.acc_camera[i][1]),
                             double(frame.acc_camera[i][2]));
    const Mat3f& R = frame.R_camera_bone[i];
    if (!finite3(R.data(), 9))
      return Status::failure(ErrorKind::kValue, "R_camera_bone[%d]: expected finite values, got a NaN or inf", i);
    const float orth = (R.transpose() * R - Mat3f::Identity()).cwiseAbs().maxCoeff();
    const float det = R.determinant();
    if (orth > kRotationTolerance || std::abs(det - 1.0f) > kRotationTolerance)
      return Status::failure(ErrorKind::kValue,
                             "R_camera_bone[%d]: expected a rotation (|R^T R - I| and |det - 1| <= %g), got "
                             "|R^T R - I| = %g, det = %g",
                             i, double(kRotationTolerance), double(orth), double(det));
  }
  if (frame_options.first_tran && !finite3(frame_options.first_tran->data(), 3))
    return Status::failure(ErrorKind::kValue, "first_tran: expected finite values, got a NaN or inf");
  return {};
}

Status Estimator::step(const SensorFrame& frame, const FrameOptions& fo, Estimate& out) noexcept {
  if (Status v = validate_frame(frame, fo); !v.ok()) return v;
  State& s = *state_;
  const EstimatorOptions& o = options_;
  const auto& nets = *weights_;
  const Landmarks& k2 = frame.kp2d;

  // Step 1: c as the float64 mean of the float32 confidences.
  double conf_sum = 0;
  for (const auto& p : k2) conf_sum += static_cast<double>(p[2]);
  const double c = conf_sum / kNumLandmarks;
  const bool visual = c > o.conf_lo || fo.first_frame;
  // The only input that makes the visual branch ill-defined: a degenerate bbox (rnn4 would see inf).
  std::span<float> input(s.input);
  if (visual) {
    if (!normalise_landmarks(k2, input.subspan(kImuFloats, kLandmarkFloats)))
      return Status::failure(ErrorKind::kValue,
                             "kp2d: expected landmarks spanning a non-empty box for the visual branch, got a "
                             "bbox scale of 0 (all 33 points coincide)");
  }

  Estimate& e = out;
  e.branches = Branches{};
  e.ncalls.fill(0);
  e.confidence = c;
  e.has_pc = false;
  e.k_lerp = 0;
  auto run = [&](Net n, int in_size) {
    nn::step(nets.net(n), s.nets[index(n)], std::span<const float>(s.input.data(), in_size),
             std::span<float>(s.output.data(), net_output_size(n)));
    ++e.ncalls[index(n)];
  };
  const std::span<const float> output(s.output);

  // Step 2: root-frame and camera-frame IMU blocks. R = camera_R_root = the pelvis IMU's bone.
  const Mat3f& R = frame.R_camera_bone[body::kRootImu];
  const Mat3f Rt = R.transpose();
  for (int i = 0; i < kNumImus; ++i) {
    const Vec3f a_root = Rt * frame.acc_camera[i];
    const Mat3f o_root = Rt * frame.R_camera_bone[i];
    for (int d = 0; d < 3; ++d) {
      s.imu_root[3 * i + d] = a_root[d];
      s.imu_camera[3 * i + d] = frame.acc_camera[i][d];
    }
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 3; ++col) {
        s.imu_root[kAccFloats + 9 * i + 3 * r + col] = o_root(r, col);
        s.imu_camera[kAccFloats + 9 * i + 3 * r + col] = frame.R_camera_bone[i](r, col);
      }
  }
  auto put_imu = [&](const std::array<float, kImuFloats>& imu) { std::copy(imu.begin(), imu.end(), s.input.begin()); };

  // Step 5 first (its normalised landmarks already sit in the input buffer): rnn4 on real data.
  if (visual) {
    e.branches.visual = true;
    put_imu(s.imu_camera);
    run(Net::kRnn4, net_input_size(Net::kRnn4));
    get_joints(output, e.j3dc);
    for (int n = 0; n < kNumBodyJoints; ++n) s.j3dr_v[n] = Rt * e.j3dc[n];
  }
  // rnn6 on real data: [a^c, o^c, raw landmarks, rnn4 joints].
  auto run_rnn6_real = [&] {
    put_imu(s.imu_camera);
    put_landmarks(k2, input.subspan(kImuFloats, kLandmarkFloats));
    put_joints(e.j3dc, input.subspan(kImuFloats + kLandmarkFloats, kJointFloats));
    run(Net::kRnn6, net_input_size(Net::kRnn6));
    e.pc = Vec3f(output[0], output[1], output[2]);
    e.has_pc = true;
  };

  // Step 3: rnn2 (inertial joints, root frame). The spec's order (rnn2, rnn3, then rnn4) does not
  // matter: each net has its own state and rnn4 reads no rnn2/rnn3 output.
  put_imu(s.imu_root);
  run(Net::kRnn2, net_input_size(Net::kRnn2));
  get_joints(output, e.j3dr_i);
  // Step 4: rnn3 (root velocity / 3, root frame).
  put_joints(e.j3dr_i, input.subspan(kImuFloats, kJointFloats));
  run(Net::kRnn3, net_input_size(Net::kRnn3));
  e.vr = Vec3f(output[0], output[1], output[2]);

  if (visual && fo.first_frame) {
    e.branches.rnn6_first_frame = true;
    run_rnn6_real();
  }
  // Step 6: fusion of the joints.
  if (c >= o.conf_hi) {
    e.branches.high = true;
    e.j3dr = s.j3dr_v;
    run_rnn6_real();
  } else if (c > o.conf_lo) {
    e.branches.lerp = true;
    e.k_lerp = (c - o.conf_lo) / (o.conf_hi - o.conf_lo);
    const float w_inertial = static_cast<float>(1.0 - e.k_lerp), w_visual = static_cast<float>(e.k_lerp);
    for (int n = 0; n < kNumBodyJoints; ++n) e.j3dr[n] = e.j3dr_i[n] * w_inertial + s.j3dr_v[n] * w_visual;
    run_rnn6_real();
  } else {
    e.branches.low = true;
    e.j3dr = e.j3dr_i;
  }

  // Step 7: rnn7 (6D global rotations, root frame) and rnn8 (contact).
  put_imu(s.imu_root);
  put_joints(e.j3dr, input.subspan(kImuFloats, kJointFloats));
  run(Net::kRnn7, net_input_size(Net::kRnn7));
  std::copy_n(s.output.begin(), e.poseg6d.size(), e.poseg6d.begin());
  run(Net::kRnn8, net_input_size(Net::kRnn8));
  for (int k = 0; k < kNumFeet; ++k) e.contact[k] = sigmoid(output[k]);

  // Step 8: root-frame globals -> locals, then L_0 := R.
  for (int j = 0; j < kNumJoints; ++j) {
    math::Vec6f r6d;
    for (int d = 0; d < 6; ++d) r6d[d] = e.poseg6d[6 * j + d];
    s.root_G[j] = math::r6d_to_matrix<float>(r6d);
  }
  body::inverse_kinematics_rotations(s.root_G, e.local_rotations);
  e.local_rotations[0] = R;

  // Step 10: one-time feedback of the fused joints into rnn2's state (overwrites this frame's).
  if (c >= o.conf_hi && o.use_imu_updater && s.first_reach) {
    s.first_reach = false;
    put_joints(e.j3dr, input.first(kJointFloats));
    nn::set_state_from_init_net(nets.net(Net::kRnn2), s.nets[index(Net::kRnn2)],
                                std::span<const float>(s.input.data(), kJointFloats));
    e.branches.feedback = true;
  }

  // Step 11: feet from the bone FK of the root-frame globals, rotated into the camera frame.
  body::bone_forward_kinematics(*body_, s.root_G, s.bone_joints);
  for (int k = 0; k < kNumFeet; ++k) e.pfoot[k] = R * s.bone_joints[kFootJoint[k]];

  // Step 12: root displacement from velocity or from the supporting foot.
  const double max_contact = std::max(e.contact[0], e.contact[1]);
  if (max_contact < o.contact_threshold || !s.has_last_pfoot) {
    e.branches.velocity = true;
    e.disp = (R * e.vr) * static_cast<float>(kVelocityScale) / kFps;
  } else {
    e.branches.footlock = true;
    const int support = e.contact[1] > e.contact[0] ? 1 : 0;  // argmax, ties -> left
    e.disp = s.last_pfoot[support] - e.pfoot[support];
  }
  Vec3f t;
  if (s.has_last_tran) {
    t = s.last_tran + e.disp;
  } else {
    e.branches.tran_from_v = true;
    t = e.disp;
  }
  e.tran_disp = t;

  // Step 13: blend toward the visual root, only when vision is trusted.
  if (c >= o.conf_hi) {
    e.branches.visual_blend_zone = true;
    const double k = std::min(1.0, (c - o.conf_lo) / (o.conf_hi - o.conf_lo));
    if (static_cast<double>((e.pc - t).norm()) > o.distance_threshold_m || o.translation_filter > 1) {
      e.branches.jump = true;
      t = e.pc;
    } else {
      e.branches.blend = true;
      const double w = o.translation_filter * k;
      t = t * static_cast<float>(1.0 - w) + e.pc * static_cast<float>(w);
    }
  }
  e.tran_blend = t;

  // Step 14: flat floor. Projections on gravity are vectors; the lower foot has the larger one.
  if (o.use_flat_floor) {
    const Vec3f& g = camera_gravity_;
    auto project = [&](int k) -> Vec3f { return (e.pfoot[k] + t).dot(g) * g; };
    if (s.floor_len < kFloorSamples && !fo.first_frame && !fo.first_tran && max_contact > o.contact_threshold &&
        c >= o.conf_hi) {
      const Vec3f q0 = project(0), q1 = project(1);
      if (q0.norm() < q1.norm()) {
        s.floor[s.floor_len++] = q1;
        e.branches.floor_collect_p1 = true;
      } else {
        s.floor[s.floor_len++] = q0;
        e.branches.floor_collect_p0 = true;
      }
    }
    if (s.floor_len >= kFloorSamples && max_contact > o.contact_threshold) {
      const Vec3f q0 = project(0), q1 = project(1);
      Vec3f f = Vec3f::Zero();
      for (int i = kFloorSamples - kFloorMeanSamples; i < kFloorSamples; ++i) f += s.floor[i];
      f /= static_cast<float>(kFloorMeanSamples);
      // The else-if is the original's: foot 0 is tried when foot 1 is lower but out of tolerance.
      if (q0.norm() < q1.norm() && static_cast<double>((f - q1).norm()) < o.height_tolerance_m) {
        t += f - q1;
        e.branches.floor_fix_p1 = true;
      } else if (static_cast<double>((f - q0).norm()) < o.height_tolerance_m) {
        t += f - q0;
        e.branches.floor_fix_p0 = true;
      }
    }
  }
  e.tran_floor = t;

  // Step 15: first-frame override.
  if (fo.first_tran) {
    t = *fo.first_tran;
    e.branches.override_first_tran = true;
  } else if (fo.first_frame) {
    t = e.pc;
    e.branches.override_pc = true;
  }
  e.tran_override = t;
  // Step 16.
  s.last_pfoot = e.pfoot;
  s.has_last_pfoot = true;

  // Step 17: synthetic landmarks of the estimate: FK of (L, t) and the 33 landmark sites (only
  // those sites are skinned, not the whole mesh).
  const bool need_synthetic = o.use_reprojection || o.use_vision_updater;
  if (need_synthetic) {
    auto compute = [&] {
      body::forward_kinematics(*body_, e.local_rotations, t, s.global, e.jw);
      body::landmark_positions(*body_, s.global, e.jw, e.m33);
      e.branches.mesh_fk = true;
    };
    if (!o.live) {
      compute();
    } else if (s.update_vision_count == 0) {
      compute();
      s.cached_m33 = e.m33;
      s.cached_jw = e.jw;
      s.update_vision_count = o.live_update_frequency;
    } else {
      e.m33 = s.cached_m33;
      e.jw = s.cached_jw;
      --s.update_vision_count;
    }
  }

  // Step 18: closed-form reprojection translation step, on a shifted copy of the landmarks.
  if (o.use_reprojection && c > o.conf_lo) {
    e.branches.reproj = true;
    const float smooth = static_cast<float>(o.reprojection_smooth);
    float ax = 0, bx = 0, by = 0;
    for (int n = 0; n < kNumLandmarks; ++n) {
      const Vec3f& m = e.m33[n];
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
      const Vec3f m = e.m33[n] + dxy;
      const float p = k2[n][2], z2 = m.z() * m.z();
      az += p * (m.x() * m.x() + m.y() * m.y()) / (z2 * z2);
      bz += p * ((m.x() / m.z() - k2[n][0]) * m.x() / z2 + (m.y() / m.z() - k2[n][1]) * m.y() / z2);
    }
    az += smooth;
    t += Vec3f(0.0f, 0.0f, bz / az);
  }
  e.tran_reproj = t;

  // Step 19: vision updater, rnn6 before rnn4, synthetic confidence 1.
  if (o.use_vision_updater && c <= o.conf_lo && (!o.live || s.update_vision_count == o.live_update_frequency)) {
    e.branches.vision_updater = true;
    for (int n = 0; n < kNumLandmarks; ++n) {
      const Vec3f& m = e.m33[n];
      s.synthetic[n] = {m.x() / m.z(), m.y() / m.z(), 1.0f};
    }
    put_imu(s.imu_camera);
    put_landmarks(s.synthetic, input.subspan(kImuFloats, kLandmarkFloats));
    for (int n = 0; n < kNumBodyJoints; ++n)
      for (int d = 0; d < 3; ++d) s.input[kImuFloats + kLandmarkFloats + 3 * n + d] = e.jw[n + 1][d] - e.jw[0][d];
    run(Net::kRnn6, net_input_size(Net::kRnn6));
    // A synthetic bbox cannot be degenerate unless the body collapsed to a point; then rnn4 keeps
    // its state rather than swallowing inf.
    if (normalise_landmarks(s.synthetic, input.subspan(kImuFloats, kLandmarkFloats))) {
      run(Net::kRnn4, net_input_size(Net::kRnn4));
      get_joints(output, e.upd_rnn4_out);
    }
  }

  // Step 20.
  s.last_tran = t;
  s.has_last_tran = true;
  e.p_camera_root = t;
  e.floor_len = s.floor_len;
  return {};
}

}  // namespace robustcap::fusion
