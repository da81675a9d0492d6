// Whole-sequence evaluation: both motions through the same body, then every metric (spec §9.2).
#include <cmath>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/eval/metrics.h"
#include "robustcap/math/filled.h"

namespace robustcap::eval {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

double mean_of(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double sum = 0;
  for (double x : v) sum += x;
  return sum / static_cast<double>(v.size());
}

// One posed body with the root joint at the origin, root orientation kept; buffers reused per frame.
struct PosedBody {
  std::array<Mat3f, body::kNumJoints> global = math::identity_matrices<body::kNumJoints>();
  std::array<Vec3f, body::kNumJoints> joints = math::zero_vectors<body::kNumJoints>();
  std::vector<Vec3f> vertices;
  std::vector<Vec3f> keypoints;

  void pose(const MetricsModel& model, std::span<const Mat3f> local) {
    const body::BodyModel& b = model.body();
    body::forward_kinematics(b, local, Vec3f::Zero(), global, joints);
    if (b.has_mesh()) body::skin_vertices(b, global, joints, vertices);
    if (model.keypoint_set() == KeypointSet::kH36m14) {
      for (int k = 0; k < kNumH36mKeypoints; ++k) {
        Vec3f p = Vec3f::Zero();
        for (const auto& [v, w] : model.regressor_rows()[static_cast<std::size_t>(k)]) {
          p += w * vertices[static_cast<std::size_t>(v)];
        }
        keypoints[static_cast<std::size_t>(k)] = p;
      }
      // Pelvis-centred (spec §9.2): keypoint 0 of the H36M ordering is the pelvis.
      const Vec3f pelvis = keypoints[0];
      for (auto& p : keypoints) p -= pelvis;
    } else {
      // The root joint is already at the origin.
      for (int j = 0; j < body::kNumJoints; ++j) keypoints[static_cast<std::size_t>(j)] = joints[static_cast<std::size_t>(j)];
    }
  }

  explicit PosedBody(const MetricsModel& model)
      : vertices(model.has_mesh() ? model.body().rest_vertices().size() : 0),
        keypoints(static_cast<std::size_t>(model.num_keypoints())) {}
};

void check_motion(const MotionView& m, std::string_view name) {
  const auto frames = static_cast<std::size_t>(m.frames);
  if (m.pose.size() != frames * body::kNumJoints) {
    throw Error(ErrorKind::kShape, std::string(name) + ": pose holds " + std::to_string(m.pose.size()) +
                                       " rotations, expected " + std::to_string(m.frames) + " frames x 24");
  }
  if (!m.tran.empty() && m.tran.size() != frames) {
    throw Error(ErrorKind::kShape, std::string(name) + ": tran is [" + std::to_string(m.tran.size()) +
                                       ",3], expected [" + std::to_string(m.frames) + ",3]");
  }
}

}  // namespace

MetricsModel::MetricsModel(const body::BodyModel& body) : body_(&body) {}

MetricsModel::MetricsModel(const body::BodyModel& body, std::span<const float> regressor, std::int64_t rows,
                           std::int64_t cols, std::string_view source)
    : body_(&body), keypoint_set_(KeypointSet::kH36m14) {
  const std::string src(source);
  if (!body.has_mesh()) {
    throw Error(ErrorKind::kUsage, src + ": a joint regressor needs a body with a mesh (pass an SMPL .npz as --body)");
  }
  const auto vertices = static_cast<std::int64_t>(body.rest_vertices().size());
  if (rows < kNumH36mKeypoints || cols != vertices ||
      static_cast<std::int64_t>(regressor.size()) != rows * cols) {
    throw Error(ErrorKind::kShape, src + ": regressor is [" + std::to_string(rows) + "," + std::to_string(cols) +
                                       "], expected [>=14," + std::to_string(vertices) + "]");
  }
  for (int k = 0; k < kNumH36mKeypoints; ++k) {
    auto& row = regressor_rows_[static_cast<std::size_t>(k)];
    for (std::int64_t v = 0; v < cols; ++v) {
      const float w = regressor[static_cast<std::size_t>(k * cols + v)];
      if (!std::isfinite(w)) {
        throw Error(ErrorKind::kValue, src + ": regressor row " + std::to_string(k) + " column " +
                                           std::to_string(v) + " is not finite");
      }
      if (w != 0.0f) row.emplace_back(static_cast<int>(v), w);
    }
  }
}

int MetricsModel::num_keypoints() const noexcept {
  return keypoint_set_ == KeypointSet::kH36m14 ? kNumH36mKeypoints : body::kNumJoints;
}

SequenceMetrics evaluate_sequence(const MetricsModel& model, const MotionView& predicted, const MotionView& truth,
                                  const MetricsOptions& options, std::string_view predicted_name,
                                  std::string_view truth_name) {
  options.validate();
  if (predicted.frames != truth.frames) {
    throw Error(ErrorKind::kShape, std::string(predicted_name) + " has " + std::to_string(predicted.frames) +
                                       " frames, " + std::string(truth_name) + " has " +
                                       std::to_string(truth.frames) + ": expected equal frame counts");
  }
  if (predicted.frames <= 0) throw Error(ErrorKind::kValue, std::string(predicted_name) + ": no frames to evaluate");
  check_motion(predicted, predicted_name);
  check_motion(truth, truth_name);

  const int frames = predicted.frames;
  const auto nf = static_cast<std::size_t>(frames);
  const int num_kp = model.num_keypoints();
  SequenceMetrics out;
  out.keypoint_set = model.keypoint_set();
  out.frames = frames;
  out.has_mesh = model.has_mesh();
  out.mpjpe_per_frame_m.resize(nf);
  out.pa_mpjpe_per_frame_m.resize(nf);
  if (out.has_mesh) out.pve_per_frame_m.resize(nf);
  out.sip_error_per_frame_deg.resize(nf);
  out.angular_error_per_frame_deg.resize(nf);
  out.joint_position_error_per_frame_cm.resize(nf);
  out.mpjpe_per_keypoint_m.assign(static_cast<std::size_t>(num_kp), 0.0);

  PosedBody pred_body(model);
  PosedBody true_body(model);
  std::vector<Vec3f> pred_joints(nf * body::kNumJoints);
  std::vector<Vec3f> true_joints(nf * body::kNumJoints);

  for (std::size_t t = 0; t < nf; ++t) {
    pred_body.pose(model, predicted.pose.subspan(t * body::kNumJoints, body::kNumJoints));
    true_body.pose(model, truth.pose.subspan(t * body::kNumJoints, body::kNumJoints));

    double kp_sum = 0;
    for (int k = 0; k < num_kp; ++k) {
      const double d = (pred_body.keypoints[static_cast<std::size_t>(k)] - true_body.keypoints[static_cast<std::size_t>(k)])
                           .cast<double>()
                           .norm();
      kp_sum += d;
      out.mpjpe_per_keypoint_m[static_cast<std::size_t>(k)] += d;
    }
    out.mpjpe_per_frame_m[t] = kp_sum / num_kp;
    out.pa_mpjpe_per_frame_m[t] = procrustes_mean_distance_m(pred_body.keypoints, true_body.keypoints);
    if (out.has_mesh) out.pve_per_frame_m[t] = mean_distance_m(pred_body.vertices, true_body.vertices);

    double angle_sum = 0;
    double position_sum = 0;
    for (int j = 0; j < body::kNumJoints; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      const double angle_deg = angle_between_rad(pred_body.global[ju], true_body.global[ju]) * kRadToDeg;
      const double position_cm = (pred_body.joints[ju] - true_body.joints[ju]).cast<double>().norm() * 100.0;
      angle_sum += angle_deg;
      position_sum += position_cm;
      out.angular_error_per_joint_deg[ju] += angle_deg;
      out.position_error_per_joint_cm[ju] += position_cm;
      pred_joints[t * body::kNumJoints + ju] = pred_body.joints[ju];
      true_joints[t * body::kNumJoints + ju] = true_body.joints[ju];
    }
    double sip_sum = 0;
    for (int j : kSipJoints) {
      sip_sum += angle_between_rad(pred_body.global[static_cast<std::size_t>(j)],
                                   true_body.global[static_cast<std::size_t>(j)]) *
                 kRadToDeg;
    }
    out.angular_error_per_frame_deg[t] = angle_sum / body::kNumJoints;
    out.joint_position_error_per_frame_cm[t] = position_sum / body::kNumJoints;
    out.sip_error_per_frame_deg[t] = sip_sum / static_cast<double>(kSipJoints.size());
  }

  for (auto& v : out.mpjpe_per_keypoint_m) v /= frames;
  for (auto& v : out.angular_error_per_joint_deg) v /= frames;
  for (auto& v : out.position_error_per_joint_cm) v /= frames;

  // Jitter on root-aligned joints, as PIP evaluates poses without translation; m/s^3 -> km/s^3.
  out.jitter_per_frame_km_s3 = jitter_per_frame_m_s3(pred_joints, body::kNumJoints, options.fps);
  for (auto& v : out.jitter_per_frame_km_s3) v /= 1000.0;
  std::vector<double> truth_jitter = jitter_per_frame_m_s3(true_joints, body::kNumJoints, options.fps);
  out.truth_jitter_km_s3 = mean_of(truth_jitter) / 1000.0;

  out.has_translation = options.evaluate_translation && !predicted.tran.empty() && !truth.tran.empty();
  if (out.has_translation) {
    for (int a = 0; a < kNumTranslationAlignments; ++a) {
      auto errors = translation_errors_m(predicted.tran, truth.tran, kTranslationAlignments[static_cast<std::size_t>(a)]);
      out.translation_error_m[static_cast<std::size_t>(a)] = mean_of(errors);
      out.translation_error_per_frame_m[static_cast<std::size_t>(a)] = std::move(errors);
    }
  }

  out.mpjpe_m = mean_of(out.mpjpe_per_frame_m);
  out.pa_mpjpe_m = mean_of(out.pa_mpjpe_per_frame_m);
  out.pve_m = mean_of(out.pve_per_frame_m);
  out.sip_error_deg = mean_of(out.sip_error_per_frame_deg);
  out.angular_error_deg = mean_of(out.angular_error_per_frame_deg);
  out.joint_position_error_cm = mean_of(out.joint_position_error_per_frame_cm);
  out.jitter_km_s3 = mean_of(out.jitter_per_frame_km_s3);
  return out;
}

SequenceMetrics mean_over_sequences(std::span<const SequenceMetrics> sequences) {
  if (sequences.empty()) throw Error(ErrorKind::kValue, "mean over sequences: no sequences");
  SequenceMetrics out;
  out.keypoint_set = sequences.front().keypoint_set;
  out.has_mesh = true;
  out.has_translation = true;
  out.mpjpe_per_keypoint_m.assign(sequences.front().mpjpe_per_keypoint_m.size(), 0.0);
  const double n = static_cast<double>(sequences.size());
  for (const auto& s : sequences) {
    if (s.keypoint_set != out.keypoint_set) {
      throw Error(ErrorKind::kValue, "mean over sequences: mixed keypoint sets (" +
                                         std::string(to_string(out.keypoint_set)) + " and " +
                                         std::string(to_string(s.keypoint_set)) + ")");
    }
    out.frames += s.frames;
    out.has_mesh = out.has_mesh && s.has_mesh;
    out.has_translation = out.has_translation && s.has_translation;
    out.mpjpe_m += s.mpjpe_m / n;
    out.pa_mpjpe_m += s.pa_mpjpe_m / n;
    out.pve_m += s.pve_m / n;
    out.sip_error_deg += s.sip_error_deg / n;
    out.angular_error_deg += s.angular_error_deg / n;
    out.joint_position_error_cm += s.joint_position_error_cm / n;
    out.jitter_km_s3 += s.jitter_km_s3 / n;
    out.truth_jitter_km_s3 += s.truth_jitter_km_s3 / n;
    for (std::size_t a = 0; a < out.translation_error_m.size(); ++a) out.translation_error_m[a] += s.translation_error_m[a] / n;
    for (std::size_t j = 0; j < out.angular_error_per_joint_deg.size(); ++j) {
      out.angular_error_per_joint_deg[j] += s.angular_error_per_joint_deg[j] / n;
      out.position_error_per_joint_cm[j] += s.position_error_per_joint_cm[j] / n;
    }
    for (std::size_t k = 0; k < out.mpjpe_per_keypoint_m.size() && k < s.mpjpe_per_keypoint_m.size(); ++k) {
      out.mpjpe_per_keypoint_m[k] += s.mpjpe_per_keypoint_m[k] / n;
    }
  }
  if (!out.has_mesh) out.pve_m = 0;
  if (!out.has_translation) out.translation_error_m = {};
  return out;
}

}  // namespace robustcap::eval
