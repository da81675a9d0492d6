#include "robustcap/live/calibration.h"

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
#include "robustcap/fusion/sensor_frame.h"

namespace robustcap::live {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr float kUnitQuaternionTolerance = 1e-2f;  // DOT quaternions are unit to ~1e-6; 1e-2 catches garbage

std::string imu_label(int imu) { return "IMU " + std::to_string(imu) + " (" + std::string(body::imu_name(imu)) + ")"; }

std::string fixed(double v, int digits = 2) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << v;
  return s.str();
}

// Problems of one IMU's hold, empty when it is usable.
std::string hold_problem(const HoldStats& stats, const CalibrationOptions& options) {
  if (stats.samples < options.min_samples)
    return "sent " + std::to_string(stats.samples) + " readings, expected at least " +
           std::to_string(options.min_samples) + " (is it connected and streaming?)";
  if (stats.angular_spread_deg > options.stillness.max_angular_spread_deg)
    return "moved " + fixed(stats.angular_spread_deg) + " deg from its mean orientation, expected at most " +
           fixed(options.stillness.max_angular_spread_deg) + " deg (hold still)";
  if (stats.acc_variance > options.stillness.max_acc_variance)
    return "acceleration variance " + fixed(stats.acc_variance, 4) + " (m/s^2)^2, expected at most " +
           fixed(options.stillness.max_acc_variance, 4) + " (hold still)";
  return {};
}

void check_frames_size(std::span<const RawImuFrame> frames, const CalibrationOptions& options, const char* step) {
  options.validate();
  if (static_cast<int>(frames.size()) < options.min_samples)
    throw Error(ErrorKind::kMissing, std::string(step) + ": " + std::to_string(frames.size()) +
                                         " readings, expected at least " + std::to_string(options.min_samples));
}

HoldStats reference_hold(std::span<const RawImuFrame> frames, const CalibrationOptions& options, const char* step) {
  check_frames_size(frames, options, step);
  const HoldStats stats = summarize_hold(frames, options.reference_imu);
  const std::string problem = hold_problem(stats, options);
  if (!problem.empty())
    throw Error(stats.samples < options.min_samples ? ErrorKind::kMissing : ErrorKind::kValue,
                std::string(step) + ": " + imu_label(options.reference_imu) + " " + problem);
  return stats;
}

nlohmann::json mat_json(const Mat3f& R) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({R(r, 0), R(r, 1), R(r, 2)});
  return rows;
}

const nlohmann::json& at_key(const nlohmann::json& j, const std::string& key, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) throw Error(ErrorKind::kMissing, where + ": no key '" + key + "'");
  return j.at(key);
}

float number(const nlohmann::json& j, const std::string& where) {
  if (!j.is_number()) throw Error(ErrorKind::kFormat, where + ": expected a number, got " + std::string(j.type_name()));
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error(ErrorKind::kValue, where + ": expected a finite number, got " + std::to_string(v));
  return static_cast<float>(v);
}

Mat3f rotation_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3)
    throw Error(ErrorKind::kShape, where + ": expected 3x3 numbers, got " +
                                       (j.is_array() ? std::to_string(j.size()) + " rows" : std::string(j.type_name())));
  Mat3f R;
  for (int r = 0; r < 3; ++r) {
    if (!j[r].is_array() || j[r].size() != 3)
      throw Error(ErrorKind::kShape, where + ": row " + std::to_string(r) + ": expected 3 numbers");
    for (int c = 0; c < 3; ++c) R(r, c) = number(j[r][c], where + "[" + std::to_string(r) + "][" + std::to_string(c) + "]");
  }
  if (!math::is_rotation(R, fusion::kRotationTolerance))
    throw Error(ErrorKind::kValue, where + ": expected a rotation matrix, got det " + fixed(R.determinant(), 4) +
                                       ", |R^T R - I| " +
                                       fixed((R.transpose() * R - Mat3f::Identity()).cwiseAbs().maxCoeff(), 4));
  return R;
}

Vec3f vec3_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw Error(ErrorKind::kShape, where + ": expected 3 numbers");
  return Vec3f(number(j[0], where + "[0]"), number(j[1], where + "[1]"), number(j[2], where + "[2]"));
}

}  // namespace

std::string_view to_string(HoldPose pose) noexcept { return pose == HoldPose::kTPose ? "t-pose" : "n-pose"; }

bool parse_hold_pose(std::string_view text, HoldPose& pose) noexcept {
  if (text == "t-pose" || text == "tpose" || text == "T") {
    pose = HoldPose::kTPose;
    return true;
  }
  if (text == "n-pose" || text == "npose" || text == "N") {
    pose = HoldPose::kNPose;
    return true;
  }
  return false;
}

std::array<Mat3f, body::kNumImus> hold_pose_bone_orientations(HoldPose pose) {
  // Local rotations of the pose on the rest (T-pose) skeleton, composed down the tree: the IMU bones'
  // global rotations. Only the shoulders differ between the two poses.
  std::array<Mat3f, body::kNumJoints> local;
  local.fill(Mat3f::Identity());
  if (pose == HoldPose::kNPose) {
    const float quarter = static_cast<float>(std::numbers::pi / 2);
    // The left arm points along +X (subject's left); -90 deg about +Z (forward) turns +X into -Y (down).
    local[body::index(body::Joint::kLeftShoulder)] = math::rotation_z(-quarter);
    local[body::index(body::Joint::kRightShoulder)] = math::rotation_z(quarter);
  }
  std::array<Mat3f, body::kNumJoints> global;
  for (int j = 0; j < body::kNumJoints; ++j)
    global[j] = body::kParents[j] < 0 ? local[j] : Mat3f(global[body::kParents[j]] * local[j]);
  std::array<Mat3f, body::kNumImus> out;
  for (int i = 0; i < body::kNumImus; ++i) out[i] = global[body::kImuJoint[i]];
  return out;
}

Mat3f model_R_sensor_axes_aligned() {
  Mat3f R;
  R << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  return R;
}

Mat3f sensor_R_camera_axes_aligned() {
  Mat3f R;
  R << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  return R;
}

void StillnessOptions::validate() const {
  if (!(max_angular_spread_deg > 0) || !std::isfinite(max_angular_spread_deg))
    throw Error(ErrorKind::kValue, "StillnessOptions.max_angular_spread_deg: expected > 0, got " +
                                       std::to_string(max_angular_spread_deg));
  if (!(max_acc_variance > 0) || !std::isfinite(max_acc_variance))
    throw Error(ErrorKind::kValue,
                "StillnessOptions.max_acc_variance: expected > 0, got " + std::to_string(max_acc_variance));
}

void CalibrationOptions::validate() const {
  if (reference_imu < 0 || reference_imu >= body::kNumImus)
    throw Error(ErrorKind::kValue, "CalibrationOptions.reference_imu: expected 0..5, got " + std::to_string(reference_imu));
  if (samples < 1)
    throw Error(ErrorKind::kValue, "CalibrationOptions.samples: expected >= 1, got " + std::to_string(samples));
  if (min_samples < 1 || min_samples > samples)
    throw Error(ErrorKind::kValue, "CalibrationOptions.min_samples: expected 1.." + std::to_string(samples) +
                                       " (samples), got " + std::to_string(min_samples));
  stillness.validate();
}

HoldStats summarize_hold(std::span<const RawImuFrame> frames, int imu) {
  HoldStats stats;
  std::vector<Vec4f> quaternions;
  quaternions.reserve(frames.size());
  Eigen::Vector3d acc_sum = Eigen::Vector3d::Zero();
  for (const RawImuFrame& f : frames) {
    if (!f.present[imu]) continue;
    quaternions.push_back(f.inertial_q_sensor[imu].normalized());
    acc_sum += f.acc_inertial[imu].cast<double>();
  }
  stats.samples = static_cast<int>(quaternions.size());
  if (stats.samples == 0) return stats;
  const Vec4f mean_q = math::quaternion_mean(std::span<const Vec4f>(quaternions));
  stats.inertial_R_sensor = math::quaternion_to_matrix(mean_q);
  const Eigen::Vector3d mean_acc = acc_sum / stats.samples;
  stats.mean_acc_inertial = mean_acc.cast<float>();
  double sq_angle = 0, acc_var = 0;
  for (const RawImuFrame& f : frames) {
    if (!f.present[imu]) continue;
    const Mat3f R = math::quaternion_to_matrix(Vec4f(f.inertial_q_sensor[imu].normalized()));
    const double angle = math::rotation_angle_between(stats.inertial_R_sensor, R) * kRadToDeg;
    stats.angular_spread_deg = std::max(stats.angular_spread_deg, angle);
    sq_angle += angle * angle;
    acc_var += (f.acc_inertial[imu].cast<double>() - mean_acc).squaredNorm();
  }
  stats.angular_rms_deg = std::sqrt(sq_angle / stats.samples);
  stats.acc_variance = acc_var / stats.samples;
  return stats;
}

Status Calibration::apply(const RawImuFrame& frame, std::array<Mat3f, body::kNumImus>& camera_R_bone,
                          std::array<Vec3f, body::kNumImus>& acc_camera) const noexcept {
  for (int i = 0; i < body::kNumImus; ++i) {
    if (!frame.present[i]) return Status::failure(ErrorKind::kMissing, "imu %d (%s): no reading this frame", i, body::imu_name(i).data());
    const Vec4f& q = frame.inertial_q_sensor[i];
    if (!q.allFinite() || !frame.acc_inertial[i].allFinite())
      return Status::failure(ErrorKind::kValue, "imu %d (%s): expected finite values, got a NaN or inf", i,
                             body::imu_name(i).data());
    if (std::abs(q.norm() - 1.0f) > kUnitQuaternionTolerance)
      return Status::failure(ErrorKind::kValue, "imu %d (%s): expected a unit quaternion, got norm %g", i,
                             body::imu_name(i).data(), static_cast<double>(q.norm()));
  }
  for (int i = 0; i < body::kNumImus; ++i) {
    camera_R_bone[i] = camera_R_inertial * math::quaternion_to_matrix(frame.inertial_q_sensor[i]) * sensor_R_bone[i];
    acc_camera[i] = camera_R_inertial * frame.acc_inertial[i];
    if (subtract_acc_offset) acc_camera[i] -= acc_offset_camera[i];
  }
  return {};
}

Mat3f calibrate_model_frame(std::span<const RawImuFrame> frames, const CalibrationOptions& options) {
  const HoldStats s = reference_hold(frames, options, "model-axes hold");
  return model_R_sensor_axes_aligned() * s.inertial_R_sensor.transpose();
}

Mat3f calibrate_camera_frame(std::span<const RawImuFrame> frames, const CalibrationOptions& options) {
  const HoldStats s = reference_hold(frames, options, "camera-axes hold");
  return Mat3f(s.inertial_R_sensor * sensor_R_camera_axes_aligned()).transpose();
}

Calibration calibrate_bones(const Mat3f& model_R_inertial, const Mat3f& camera_R_inertial,
                            std::span<const RawImuFrame> frames, const CalibrationOptions& options) {
  check_frames_size(frames, options, std::string(to_string(options.pose)).c_str());
  Calibration c;
  c.model_R_inertial = model_R_inertial;
  c.camera_R_inertial = camera_R_inertial;
  c.pose = options.pose;
  c.subtract_acc_offset = options.acc_offset;
  const auto model_R_bone = hold_pose_bone_orientations(options.pose);
  std::string problems;
  bool any_missing = false;
  for (int i = 0; i < body::kNumImus; ++i) {
    const HoldStats s = summarize_hold(frames, i);
    const std::string problem = hold_problem(s, options);
    if (!problem.empty()) {
      problems += (problems.empty() ? "" : "; ") + imu_label(i) + " " + problem;
      any_missing = any_missing || s.samples < options.min_samples;
      continue;
    }
    // Eq. 3: R_SB = R_IS^T R_IM R_MB.
    c.sensor_R_bone[i] = s.inertial_R_sensor.transpose() * model_R_inertial.transpose() * model_R_bone[i];
    // Eq. 5 for free accelerations (already in the inertial frame): the still reading, camera frame.
    c.acc_offset_camera[i] = camera_R_inertial * s.mean_acc_inertial;
    c.residual_deg[i] = s.angular_rms_deg;
  }
  if (!problems.empty())
    throw Error(any_missing ? ErrorKind::kMissing : ErrorKind::kValue,
                std::string(to_string(options.pose)) + " hold: " + problems);
  return c;
}

nlohmann::json calibration_to_json(const Calibration& c) {
  nlohmann::json j;
  j["format"] = "robustcap-calibration";
  j["version"] = 1;
  j["pose"] = std::string(to_string(c.pose));
  j["model_R_inertial"] = mat_json(c.model_R_inertial);
  j["camera_R_inertial"] = mat_json(c.camera_R_inertial);
  j["subtract_acc_offset"] = c.subtract_acc_offset;
  nlohmann::json imus = nlohmann::json::array();
  for (int i = 0; i < body::kNumImus; ++i) {
    const Vec3f& a = c.acc_offset_camera[i];
    imus.push_back({{"name", std::string(body::imu_name(i))},
                    {"sensor_R_bone", mat_json(c.sensor_R_bone[i])},
                    {"acc_offset_camera", {a.x(), a.y(), a.z()}},
                    {"residual_deg", c.residual_deg[i]}});
  }
  j["imus"] = imus;
  return j;
}

Calibration calibration_from_json(const nlohmann::json& j, std::string_view source_view) {
  const std::string src(source_view);
  const nlohmann::json& format = at_key(j, "format", src);
  if (!format.is_string() || format.get<std::string>() != "robustcap-calibration")
    throw Error(ErrorKind::kFormat, src + ": format: expected \"robustcap-calibration\", got " + format.dump());
  const nlohmann::json& version = at_key(j, "version", src);
  if (!version.is_number_integer() || version.get<int>() != 1)
    throw Error(ErrorKind::kUnsupported, src + ": version: expected 1, got " + version.dump());
  Calibration c;
  const nlohmann::json& pose = at_key(j, "pose", src);
  if (!pose.is_string() || !parse_hold_pose(pose.get<std::string>(), c.pose))
    throw Error(ErrorKind::kValue, src + ": pose: expected \"t-pose\" or \"n-pose\", got " + pose.dump());
  c.model_R_inertial = rotation_json(at_key(j, "model_R_inertial", src), src + ": model_R_inertial");
  c.camera_R_inertial = rotation_json(at_key(j, "camera_R_inertial", src), src + ": camera_R_inertial");
  const nlohmann::json& sub = at_key(j, "subtract_acc_offset", src);
  if (!sub.is_boolean()) throw Error(ErrorKind::kFormat, src + ": subtract_acc_offset: expected true or false, got " + sub.dump());
  c.subtract_acc_offset = sub.get<bool>();
  const nlohmann::json& imus = at_key(j, "imus", src);
  if (!imus.is_array() || imus.size() != body::kNumImus)
    throw Error(ErrorKind::kShape, src + ": imus: expected 6 entries, got " +
                                       (imus.is_array() ? std::to_string(imus.size()) : std::string(imus.type_name())));
  for (int i = 0; i < body::kNumImus; ++i) {
    const std::string where = src + ": imus[" + std::to_string(i) + "]";
    const nlohmann::json& e = imus[i];
    const nlohmann::json& name = at_key(e, "name", where);
    if (!name.is_string() || name.get<std::string>() != body::imu_name(i))
      throw Error(ErrorKind::kValue, where + ".name: expected \"" + std::string(body::imu_name(i)) + "\", got " + name.dump());
    c.sensor_R_bone[i] = rotation_json(at_key(e, "sensor_R_bone", where), where + ".sensor_R_bone");
    c.acc_offset_camera[i] = vec3_json(at_key(e, "acc_offset_camera", where), where + ".acc_offset_camera");
    c.residual_deg[i] = number(at_key(e, "residual_deg", where), where + ".residual_deg");
  }
  return c;
}

void save_calibration(const std::filesystem::path& path, const Calibration& calibration) {
  std::ofstream f(path);
  if (!f) throw Error(ErrorKind::kIo, path.string() + ": cannot open for writing");
  f << calibration_to_json(calibration).dump(2) << "\n";
  if (!f) throw Error(ErrorKind::kIo, path.string() + ": write failed");
}

Calibration load_calibration(const std::filesystem::path& path) {
  std::ifstream f(path);
  if (!f) throw Error(ErrorKind::kIo, path.string() + ": cannot open");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const nlohmann::json::parse_error& e) {
    throw Error(ErrorKind::kFormat, path.string() + ": expected JSON, got a parse error: " + e.what());
  }
  return calibration_from_json(j, path.filename().string());
}

}  // namespace robustcap::live
