// Offline refinement (include/robustcap/refine/refinement.h): the problem per window, the gate,
// the term report.
#include "robustcap/refine/refinement.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <thread>

#include "refine/objective.h"
#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::refine {

namespace detail {

BodyTables::BodyTables(const body::BodyModel& body) {
  for (int i = 0; i < kNumJoints; ++i) {
    for (int k = 0; k < 3; ++k) {
      bones[static_cast<std::size_t>(i)][k] = body.bones()[static_cast<std::size_t>(i)][k];
      rest_joints[static_cast<std::size_t>(i)][k] = body.rest_joints()[static_cast<std::size_t>(i)][k];
    }
  }
  for (int n = 0; n < kNumLandmarks; ++n) {
    const auto& site = body.landmark_sites()[static_cast<std::size_t>(n)];
    auto& out = landmarks[static_cast<std::size_t>(n)];
    out.override_joint = body::kLandmarkJointOverride[static_cast<std::size_t>(n)];
    out.joint = site.joint;
    for (int k = 0; k < 3; ++k) {
      out.offset[k] = site.rest_offset[k];
      out.rest_position[k] = site.rest_position[k];
    }
    if (site.vertex >= 0) {
      for (const auto& [j, w] : site.weights) out.weights.emplace_back(j, w);
    }
  }
}

bool PriorCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const double* theta = parameters[0] + 3;
  const int m = prior_.best_component(theta);
  const double* U = prior_.precision_factor(m);
  const double* mu = prior_.mean(m);
  std::array<double, kPriorDims> d;
  for (int k = 0; k < kPriorDims; ++k) d[static_cast<std::size_t>(k)] = theta[k] - mu[k];
  for (int r = 0; r < kPriorDims; ++r) {
    double s = 0;
    for (int c = 0; c <= r; ++c) s += U[r * kPriorDims + c] * d[static_cast<std::size_t>(c)];
    residuals[r] = scale_ * s;
  }
  if (jacobians && jacobians[0]) {
    double* J = jacobians[0];  // row-major kPriorDims x kPoseParams
    for (int r = 0; r < kPriorDims; ++r) {
      double* row = J + r * kPoseParams;
      row[0] = row[1] = row[2] = 0;
      for (int c = 0; c < kPriorDims; ++c) row[3 + c] = c <= r ? scale_ * U[r * kPriorDims + c] : 0.0;
    }
  }
  return true;
}

}  // namespace detail

namespace {

using detail::BodyTables;
using detail::FrameData;
using detail::kNumLandmarks;
using detail::kPoseParams;

// Landmarks spec §8 leaves out: 1-9 (eyes, ears, mouth left; kept with use_head) and 31, 32 (foot
// indices).
bool landmark_used(int n, bool use_head) noexcept {
  if (n == 31 || n == 32) return false;
  return use_head || n < 1 || n > 9;
}

struct FrameParams {
  std::array<double, kPoseParams> axis_angles{};
  std::array<double, 3> root{};
};

FrameParams to_params(const fusion::SequenceResult& result, int t) {
  FrameParams p;
  for (int j = 0; j < detail::kNumJoints; ++j) {
    const math::Mat3d R = result.pose[static_cast<std::size_t>(t) * detail::kNumJoints + static_cast<std::size_t>(j)].cast<double>();
    ceres::RotationMatrixToAngleAxis(ceres::RowMajorAdapter3x3(R.data()), p.axis_angles.data() + 3 * j);
  }
  for (int k = 0; k < 3; ++k) p.root[static_cast<std::size_t>(k)] = result.p_camera_root[static_cast<std::size_t>(t)][k];
  return p;
}

void from_params(const FrameParams& p, fusion::SequenceResult& result, int t) {
  for (int j = 0; j < detail::kNumJoints; ++j) {
    math::Mat3d R;
    ceres::AngleAxisToRotationMatrix(p.axis_angles.data() + 3 * j, ceres::RowMajorAdapter3x3(R.data()));
    result.pose[static_cast<std::size_t>(t) * detail::kNumJoints + static_cast<std::size_t>(j)] = R.cast<float>();
  }
  result.p_camera_root[static_cast<std::size_t>(t)] = Vec3f(static_cast<float>(p.root[0]), static_cast<float>(p.root[1]),
                                                             static_cast<float>(p.root[2]));
}

using Landmarks = std::array<std::array<double, 3>, kNumLandmarks>;
using Globals = std::array<std::array<double, 9>, detail::kNumJoints>;

void landmarks_of(const BodyTables& body, const FrameParams& p, Landmarks& m, Globals* globals = nullptr) {
  Globals global;
  std::array<std::array<double, 3>, detail::kNumJoints> joints;
  detail::pose_body(body, p.axis_angles.data(), p.root.data(), global, joints);
  detail::posed_landmarks(body, global, joints, m);
  if (globals) *globals = global;
}

// The fixed data of frame t: keypoints in pixels, the confidences the objective uses, the online
// estimate's landmarks relative to the nose, the IMU orientations.
FrameData frame_data(const BodyTables& body, const RefineInputs& inputs, const FrameParams& online, int t,
                     const RefineOptions& options) {
  FrameData f;
  const float* kp = inputs.kp2d.data() + static_cast<std::size_t>(t) * kNumLandmarks * 3;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const double x = kp[3 * n], y = kp[3 * n + 1], c = kp[3 * n + 2];
    f.keypoints_px[2 * static_cast<std::size_t>(n)] = inputs.K(0, 0) * x + inputs.K(0, 1) * y + inputs.K(0, 2);
    f.keypoints_px[2 * static_cast<std::size_t>(n) + 1] = inputs.K(1, 1) * y + inputs.K(1, 2);
    f.confidence[static_cast<std::size_t>(n)] = landmark_used(n, options.use_head) ? c : 0.0;
    if (f.confidence[static_cast<std::size_t>(n)] > options.min_confidence) f.any_landmark = true;
  }
  Landmarks m;
  landmarks_of(body, online, m);
  for (int n = 0; n < kNumLandmarks; ++n) {
    for (int k = 0; k < 3; ++k) f.target_relative[3 * static_cast<std::size_t>(n) + k] = m[static_cast<std::size_t>(n)][k] - m[0][k];
  }
  const float* R = inputs.imu_ori.data() + static_cast<std::size_t>(t) * body::kNumImus * 9;
  for (int k = 0; k < 9 * body::kNumImus; ++k) f.imu_R[static_cast<std::size_t>(k)] = R[k];
  return f;
}

void check_inputs(const RefineInputs& inputs, const fusion::SequenceResult& online, const std::string& online_name) {
  if (inputs.frames != online.frames) {
    throw Error(ErrorKind::kShape, inputs.source + " has " + std::to_string(inputs.frames) + " frames, " + online_name +
                                       " has " + std::to_string(online.frames) + ": expected the same sequence");
  }
  const auto frames = static_cast<std::size_t>(inputs.frames);
  if (inputs.kp2d.size() != frames * kNumLandmarks * 3 || inputs.imu_ori.size() != frames * body::kNumImus * 9 ||
      online.pose.size() != frames * detail::kNumJoints || online.p_camera_root.size() != frames) {
    throw Error(ErrorKind::kShape, inputs.source + ": arrays do not hold " + std::to_string(frames) + " frames");
  }
  if (!inputs.K.allFinite() || !(inputs.K(0, 0) > 0) || !(inputs.K(1, 1) > 0)) {
    throw Error(ErrorKind::kValue, inputs.source + ": the camera intrinsics K are not a camera matrix (fx, fy > 0)");
  }
  for (std::size_t i = 0; i < inputs.kp2d.size(); ++i) {
    if (!std::isfinite(inputs.kp2d[i])) {
      throw Error(ErrorKind::kValue, inputs.source + ": kp2d frame " + std::to_string(i / (kNumLandmarks * 3)) +
                                         " landmark " + std::to_string(i / 3 % kNumLandmarks) + " is not finite");
    }
  }
  for (std::size_t i = 0; i < inputs.imu_ori.size(); ++i) {
    if (!std::isfinite(inputs.imu_ori[i])) {
      throw Error(ErrorKind::kValue, inputs.source + ": imu_ori frame " + std::to_string(i / (body::kNumImus * 9)) + " is not finite");
    }
  }
  for (std::size_t t = 0; t < frames; ++t) {
    bool finite = online.p_camera_root[t].allFinite();
    for (int j = 0; j < detail::kNumJoints && finite; ++j) finite = online.pose[t * detail::kNumJoints + static_cast<std::size_t>(j)].allFinite();
    if (!finite) throw Error(ErrorKind::kValue, online_name + ": frame " + std::to_string(t) + " holds a value that is not finite");
  }
}

// Spec §8's per-term sums at frame t (and between t − 1 and t when `prev` is given).
void add_frame_terms(const BodyTables& body, const PosePrior& prior, const RefineInputs& inputs, const FrameData& f,
                     const FrameParams& p, const FrameParams* prev, const FrameData* prev_f, const RefineOptions& options,
                     TermCosts& costs) {
  (void)prev_f;
  const RefineWeights& w = options.weights;
  Landmarks m;
  Globals global;
  landmarks_of(body, p, m, &global);
  double reprojection = 0, consistency = 0, imu = 0, angle = 0;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const double c = f.confidence[static_cast<std::size_t>(n)];
    double u = 0, v = 0;
    if (c != 0.0 && detail::project(inputs.K, m[static_cast<std::size_t>(n)], u, v)) {
      for (const double e : {u - f.keypoints_px[2 * static_cast<std::size_t>(n)], v - f.keypoints_px[2 * static_cast<std::size_t>(n) + 1]}) {
        const double s2 = options.robust_sigma_px * options.robust_sigma_px;
        reprojection += c * c * s2 * e * e / (s2 + e * e);
      }
    }
    if (n > 0) {
      for (int k = 0; k < 3; ++k) {
        const double d = (m[static_cast<std::size_t>(n)][k] - m[0][k]) - f.target_relative[3 * static_cast<std::size_t>(n) + k];
        consistency += d * d;
      }
    }
  }
  for (int i = 0; i < body::kNumImus; ++i) {
    const auto& G = global[static_cast<std::size_t>(body::kImuJoint[static_cast<std::size_t>(i)])];
    if (options.imu_term == ImuTerm::kRotationDistance) {
      std::array<double, 3> aa;
      detail::relative_axis_angle(f.imu_R.data() + 9 * i, G, aa.data());
      imu += aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2];
    } else {
      std::array<double, 3> a, b;
      ceres::RotationMatrixToAngleAxis(ceres::RowMajorAdapter3x3(f.imu_R.data() + 9 * i), a.data());
      ceres::RotationMatrixToAngleAxis(ceres::RowMajorAdapter3x3(G.data()), b.data());
      for (int k = 0; k < 3; ++k) imu += (a[k] - b[k]) * (a[k] - b[k]);
    }
  }
  for (int k = 0; k < detail::kAngleResiduals; ++k) {
    const double e = std::exp(detail::kAnglePriorSign[static_cast<std::size_t>(k)] *
                              p.axis_angles[3 + static_cast<std::size_t>(detail::kAnglePriorIndex[static_cast<std::size_t>(k)])]);
    angle += e * e;
  }
  double prior_value = 0;
  prior.best_component(p.axis_angles.data() + 3, &prior_value);
  auto& v = costs.value;
  v[static_cast<int>(Term::kReprojection)] += w.reprojection * w.reprojection * reprojection;
  v[static_cast<int>(Term::kPosePrior)] += w.pose_prior * w.pose_prior * prior_value;
  v[static_cast<int>(Term::kAnglePrior)] += w.angle_prior * w.angle_prior * angle;
  v[static_cast<int>(Term::kConsistency3d)] += w.consistency_3d * w.consistency_3d * consistency;
  v[static_cast<int>(Term::kImu)] += w.imu * w.imu * imu;
  if (prev) {
    Landmarks a;
    landmarks_of(body, *prev, a);
    double s2 = 0, s3 = 0;
    for (int n = 0; n < kNumLandmarks; ++n) {
      const double c = f.confidence[static_cast<std::size_t>(n)];
      if (c == 0.0) continue;
      double ua, va, ub, vb;
      if (detail::project(inputs.K, a[static_cast<std::size_t>(n)], ua, va) && detail::project(inputs.K, m[static_cast<std::size_t>(n)], ub, vb)) {
        s2 += c * c * (std::abs(ub - ua) + std::abs(vb - va));
      }
      for (int k = 0; k < 3; ++k) s3 += c * c * std::abs(m[static_cast<std::size_t>(n)][k] - a[static_cast<std::size_t>(n)][k]);
    }
    v[static_cast<int>(Term::kSmooth2d)] += w.smooth_2d * w.smooth_2d * s2;
    v[static_cast<int>(Term::kSmooth3d)] += w.smooth_3d * w.smooth_3d * s3;
  }
}

double frame_mean_reprojection_term(const BodyTables& body, const RefineInputs& inputs, const FrameData& f,
                                    const FrameParams& p, const RefineOptions& options) {
  Landmarks m;
  landmarks_of(body, p, m);
  double sum = 0;
  const double s2 = options.robust_sigma_px * options.robust_sigma_px;
  for (int n = 0; n < kNumLandmarks; ++n) {
    const double c = f.confidence[static_cast<std::size_t>(n)];
    double u = 0, v = 0;
    if (c == 0.0 || !detail::project(inputs.K, m[static_cast<std::size_t>(n)], u, v)) continue;
    for (const double e : {u - f.keypoints_px[2 * static_cast<std::size_t>(n)], v - f.keypoints_px[2 * static_cast<std::size_t>(n) + 1]}) {
      sum += c * c * s2 * e * e / (s2 + e * e);
    }
  }
  return sum / kNumLandmarks;
}

}  // namespace

std::string_view to_string(Term term) noexcept {
  switch (term) {
    case Term::kReprojection: return "reprojection";
    case Term::kPosePrior: return "pose_prior";
    case Term::kAnglePrior: return "angle_prior";
    case Term::kConsistency3d: return "consistency_3d";
    case Term::kImu: return "imu";
    case Term::kSmooth2d: return "smooth_2d";
    case Term::kSmooth3d: return "smooth_3d";
  }
  return "?";
}

double TermCosts::total() const noexcept {
  double s = 0;
  for (const double v : value) s += v;
  return s;
}

void RefineOptions::validate() const {
  const auto check = [](bool ok, const std::string& what) {
    if (!ok) throw Error(ErrorKind::kValue, "refine: " + what);
  };
  const RefineWeights& w = weights;
  for (const auto& [value, name] : {std::pair{w.reprojection, "reprojection"}, {w.pose_prior, "pose-prior"},
                                    {w.angle_prior, "angle-prior"}, {w.consistency_3d, "consistency-3d"}, {w.imu, "imu"},
                                    {w.smooth_2d, "smooth-2d"}, {w.smooth_3d, "smooth-3d"}}) {
    check(std::isfinite(value) && value >= 0, std::string("weight ") + name + " must be finite and >= 0, got " + std::to_string(value));
  }
  check(robust_sigma_px > 0, "robust_sigma_px must be > 0");
  check(gate > 0, "gate must be > 0");
  check(smooth_epsilon_px > 0 && smooth_epsilon_m > 0, "the smoothness epsilons must be > 0");
  check(min_confidence >= 0 && min_confidence < 1, "min_confidence must be in [0, 1)");
  check(window_frames >= 2, "window_frames must be at least 2, got " + std::to_string(window_frames));
  check(max_iterations >= 0, "max_iterations must be >= 0");
  check(translation_iterations >= 0, "translation_iterations must be >= 0");
  check(max_iterations + translation_iterations >= 1, "max_iterations + translation_iterations must be at least 1");
  check(std::isfinite(max_step) && max_step > 0, "max_step must be finite and > 0");
  check(threads >= 0, "threads must be >= 0");
}

RefineInputs inputs_of(const fusion::SensorRecording& recording, const math::Mat3d& K, std::string source) {
  RefineInputs inputs;
  inputs.source = std::move(source);
  inputs.frames = recording.frames;
  inputs.kp2d = recording.kp2d;
  inputs.imu_ori = recording.imu_ori;
  inputs.K = K;
  return inputs;
}

math::Mat3d read_camera_intrinsics(const io::NpzFile& sensor_file) {
  if (!sensor_file.contains("cam_K")) {
    throw Error(ErrorKind::kMissing, sensor_file.source() +
                                         ": no camera intrinsics 'cam_K' [3,3]; the refinement measures the landmarks "
                                         "in pixels: pass --K fx,fy,cx,cy");
  }
  const auto values = sensor_file.at_shape("cam_K", {3, 3}).to_f64("cam_K");
  math::Mat3d K;
  for (int k = 0; k < 9; ++k) K(k / 3, k % 3) = values[static_cast<std::size_t>(k)];
  if (!K.allFinite() || !(K(0, 0) > 0) || !(K(1, 1) > 0) || K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0 || K(2, 2) != 1) {
    throw Error(ErrorKind::kValue, sensor_file.source() + ": cam_K is not a camera matrix [[fx,s,cx],[0,fy,cy],[0,0,1]] with fx, fy > 0");
  }
  return K;
}

math::Mat3d parse_intrinsics(std::string_view text) {
  std::array<double, 4> v{};
  std::size_t count = 0;
  std::size_t start = 0;
  while (start <= text.size() && count < 5) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    const std::string_view part = text.substr(start, comma - start);
    double value = 0;
    const auto [ptr, ec] = std::from_chars(part.data(), part.data() + part.size(), value);
    if (ec != std::errc() || ptr != part.data() + part.size() || count >= 4) {
      throw Error(ErrorKind::kUsage, "--K: expected fx,fy,cx,cy in pixels (e.g. 1000,1000,960,540), got '" + std::string(text) + "'");
    }
    v[count++] = value;
    start = comma + 1;
  }
  if (count != 4 || !(v[0] > 0) || !(v[1] > 0)) {
    throw Error(ErrorKind::kUsage, "--K: expected fx,fy,cx,cy in pixels with fx, fy > 0, got '" + std::string(text) + "'");
  }
  math::Mat3d K = math::Mat3d::Identity();
  K(0, 0) = v[0];
  K(1, 1) = v[1];
  K(0, 2) = v[2];
  K(1, 2) = v[3];
  return K;
}

TermCosts evaluate_terms(const body::BodyModel& body, const PosePrior& prior, const RefineInputs& inputs,
                         const fusion::SequenceResult& initial, const fusion::SequenceResult& result,
                         const RefineOptions& options) {
  check_inputs(inputs, initial, "the online result");
  check_inputs(inputs, result, "the result");
  const BodyTables tables(body);
  TermCosts costs;
  FrameParams prev;
  for (int t = 0; t < inputs.frames; ++t) {
    const FrameData f = frame_data(tables, inputs, to_params(initial, t), t, options);
    const FrameParams p = to_params(result, t);
    add_frame_terms(tables, prior, inputs, f, p, t > 0 ? &prev : nullptr, nullptr, options, costs);
    prev = p;
  }
  return costs;
}

double mean_reprojection_px(const body::BodyModel& body, const RefineInputs& inputs, const fusion::SequenceResult& result,
                            const RefineOptions& options) {
  check_inputs(inputs, result, "the result");
  const BodyTables tables(body);
  double sum = 0;
  long count = 0;
  for (int t = 0; t < inputs.frames; ++t) {
    const FrameParams p = to_params(result, t);
    Landmarks m;
    landmarks_of(tables, p, m);
    const float* kp = inputs.kp2d.data() + static_cast<std::size_t>(t) * kNumLandmarks * 3;
    for (int n = 0; n < kNumLandmarks; ++n) {
      if (!landmark_used(n, options.use_head) || !(kp[3 * n + 2] > 0.5f)) continue;
      double u = 0, v = 0;
      if (!detail::project(inputs.K, m[static_cast<std::size_t>(n)], u, v)) continue;
      const double du = u - (inputs.K(0, 0) * kp[3 * n] + inputs.K(0, 1) * kp[3 * n + 1] + inputs.K(0, 2));
      const double dv = v - (inputs.K(1, 1) * kp[3 * n + 1] + inputs.K(1, 2));
      sum += std::sqrt(du * du + dv * dv);
      ++count;
    }
  }
  return count ? sum / static_cast<double>(count) : std::numeric_limits<double>::quiet_NaN();
}

fusion::SequenceResult refine_sequence(const body::BodyModel& body, const PosePrior& prior, const RefineInputs& inputs,
                                       const fusion::SequenceResult& online, const RefineOptions& options,
                                       RefineReport* report, const RefineProgress& progress) {
  options.validate();
  check_inputs(inputs, online, "the online result");
  const auto start = std::chrono::steady_clock::now();
  const BodyTables tables(body);
  fusion::SequenceResult out = online;
  RefineReport local_report;
  RefineReport& rep = report ? *report : local_report;
  rep = RefineReport{};
  rep.reprojection_px_before = mean_reprojection_px(body, inputs, online, options);
  rep.before = evaluate_terms(body, prior, inputs, online, online, options);
  const auto finish = [&] {
    rep.after = evaluate_terms(body, prior, inputs, online, out, options);
    rep.reprojection_px_after = mean_reprojection_px(body, inputs, out, options);
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  if (inputs.frames == 0) {
    finish();
    return out;
  }
  {
    const FrameParams p0 = to_params(online, 0);
    const FrameData f0 = frame_data(tables, inputs, p0, 0, options);
    if (frame_mean_reprojection_term(tables, inputs, f0, p0, options) > options.gate) {
      rep.gated = true;
      finish();
      return out;
    }
  }

  const int threads = options.threads > 0 ? options.threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const bool imu_gradient = options.imu_term == ImuTerm::kRotationDistance;
  FrameParams previous;        // the last frame of the previous window, held fixed
  bool have_previous = false;
  for (int begin = 0; begin < inputs.frames; begin += options.window_frames) {
    const int end = std::min(inputs.frames, begin + options.window_frames);
    const int n = end - begin;
    std::vector<FrameParams> params(static_cast<std::size_t>(n));
    std::vector<FrameData> data(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      params[static_cast<std::size_t>(i)] = to_params(online, begin + i);
      data[static_cast<std::size_t>(i)] = frame_data(tables, inputs, params[static_cast<std::size_t>(i)], begin + i, options);
    }
    ceres::Problem::Options problem_options;
    problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
    problem_options.loss_function_ownership = ceres::TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    int fitted = 0;
    for (int i = 0; i < n; ++i) {
      auto& p = params[static_cast<std::size_t>(i)];
      const auto& f = data[static_cast<std::size_t>(i)];
      problem.AddParameterBlock(p.axis_angles.data(), kPoseParams);
      problem.AddParameterBlock(p.root.data(), 3);
      if (!f.any_landmark) {
        problem.SetParameterBlockConstant(p.axis_angles.data());
        problem.SetParameterBlockConstant(p.root.data());
        continue;
      }
      ++fitted;
      auto* frame_cost = new ceres::AutoDiffCostFunction<detail::FrameCost, detail::kFrameResiduals, kPoseParams, 3>(
          new detail::FrameCost{&tables, &f, inputs.K, options.weights, options.robust_sigma_px, imu_gradient});
      problem.AddResidualBlock(frame_cost, nullptr, p.axis_angles.data(), p.root.data());
      if (options.weights.pose_prior > 0) {
        problem.AddResidualBlock(new detail::PriorCost(prior, options.weights.pose_prior), nullptr, p.axis_angles.data());
      }
    }
    if (have_previous) {
      problem.AddParameterBlock(previous.axis_angles.data(), kPoseParams);
      problem.AddParameterBlock(previous.root.data(), 3);
      problem.SetParameterBlockConstant(previous.axis_angles.data());
      problem.SetParameterBlockConstant(previous.root.data());
    }
    for (int i = 0; i < n; ++i) {
      FrameParams* prev = i > 0 ? &params[static_cast<std::size_t>(i) - 1] : (have_previous ? &previous : nullptr);
      const auto& f = data[static_cast<std::size_t>(i)];
      if (!prev || !f.any_landmark) continue;
      auto* smooth = new detail::SmoothCostFunction(
          detail::SmoothCost{&tables, &f, inputs.K, options.weights, options.smooth_epsilon_px, options.smooth_epsilon_m});
      problem.AddResidualBlock(smooth, nullptr, prev->axis_angles.data(), prev->root.data(),
                               params[static_cast<std::size_t>(i)].axis_angles.data(), params[static_cast<std::size_t>(i)].root.data());
    }
    if (fitted > 0) {
      ceres::Solver::Options solver;
      // Conjugate gradients on the normal equations, without a preconditioner: the bounded trust
      // region keeps the damped system well conditioned, and neither J^T J nor its block diagonal is
      // ever formed (forming them cost 2-3x the whole solve; the results agree to 0.1 mm MPJPE).
      solver.linear_solver_type = ceres::CGNR;
      solver.preconditioner_type = ceres::IDENTITY;
      solver.max_linear_solver_iterations = 20;
      solver.num_threads = threads;
      solver.logging_type = ceres::SILENT;
      solver.minimizer_progress_to_stdout = false;
      ceres::Solver::Summary summary;
      // Stage 1: the root positions alone, the poses held at the online estimate (the well-posed part:
      // where the body stands follows from the 2D landmarks once its shape is given).
      if (options.translation_iterations > 0) {
        for (int i = 0; i < n; ++i) {
          if (data[static_cast<std::size_t>(i)].any_landmark)
            problem.SetParameterBlockConstant(params[static_cast<std::size_t>(i)].axis_angles.data());
        }
        solver.max_num_iterations = options.translation_iterations;
        ceres::Solve(solver, &problem, &summary);
        for (int i = 0; i < n; ++i) {
          if (data[static_cast<std::size_t>(i)].any_landmark)
            problem.SetParameterBlockVariable(params[static_cast<std::size_t>(i)].axis_angles.data());
        }
      }
      // Stage 2: poses and positions, in bounded steps (see RefineOptions::max_step).
      solver.max_num_iterations = options.max_iterations;
      solver.initial_trust_region_radius = options.max_step;
      solver.max_trust_region_radius = options.max_step;
      if (solver.max_num_iterations > 0) ceres::Solve(solver, &problem, &summary);
    }
    rep.frames_fitted += fitted;
    ++rep.windows;
    // Frames held fixed keep the online values bit for bit (not their axis-angle round trip).
    for (int i = 0; i < n; ++i) {
      if (data[static_cast<std::size_t>(i)].any_landmark) from_params(params[static_cast<std::size_t>(i)], out, begin + i);
    }
    previous = params.back();
    have_previous = true;
    if (progress) progress(end, inputs.frames);
  }
  finish();
  return out;
}

}  // namespace robustcap::refine
