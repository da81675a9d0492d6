#include "robustcap/fusion/sequence_runner.h"

#include <cmath>
#include <cstdio>
#include <initializer_list>

#include "robustcap/base/error.h"
#include "robustcap/fusion/sensor_frame.h"
#include "recording_frames.h"

namespace robustcap::fusion {
namespace {

using detail::load_frame;

constexpr float kGravityNormTolerance = 0.01f;

// kRotationTolerance as the messages print it ("0.001").
std::string tolerance_text() {
  char text[32];
  std::snprintf(text, sizeof text, "%g", double(kRotationTolerance));
  return text;
}

[[noreturn]] void fail(ErrorKind kind, const std::string& message) { throw Error(kind, message); }

// A float32 array of shape [T, dims...] (T = -1: any), checked by name.
const io::NpyArray& f32_array(const io::NpzFile& npz, const std::string& key, std::initializer_list<std::int64_t> dims) {
  const io::NpyArray& a = npz.at_shape(key, dims);
  if (a.dtype != io::DType::kF4)
    fail(ErrorKind::kDtype, npz.source() + ": " + key + " is " + a.descr() + ", expected <f4 (float32)");
  return a;
}

std::optional<Vec3f> optional_vec3(const io::NpzFile& npz, const std::string& key) {
  if (!npz.contains(key)) return std::nullopt;
  const auto v = f32_array(npz, key, {3}).to_f32();
  const Vec3f x(v[0], v[1], v[2]);
  if (!x.allFinite()) fail(ErrorKind::kValue, npz.source() + ": " + key + ": expected finite values, got a NaN or inf");
  return x;
}

// Checks every frame with the estimator's own check, naming the file, array, frame and entry of the
// first problem: Estimator::step would reject the same frames, but only mid-run; the file is
// refused up front.
void check_frames(const SensorRecording& r) {
  SensorFrame frame;
  for (int t = 0; t < r.frames; ++t) {
    load_frame(r, t, frame);
    if (const Status s = check_sensor_frame(frame, t); !s.ok()) fail(s.kind(), r.source + ": " + std::string(s.message()));
  }
}

}  // namespace

SensorRecording read_sensor_recording(const io::NpzFile& npz) {
  SensorRecording r;
  r.source = npz.source();
  const std::string& src = r.source;
  const io::NpyArray& ori_a = f32_array(npz, "imu_ori", {-1, 6, 3, 3});
  r.frames = static_cast<int>(ori_a.shape[0]);
  const int T = r.frames;
  if (T == 0) fail(ErrorKind::kShape, src + ": imu_ori is " + ori_a.shape_text() + ", expected at least one frame");
  r.imu_ori = ori_a.to_f32();
  r.imu_acc = f32_array(npz, "imu_acc", {T, 6, 3}).to_f32();
  r.kp2d = f32_array(npz, "kp2d", {T, 33, 3}).to_f32();
  if (!npz.contains("fps")) fail(ErrorKind::kMissing, src + ": no array 'fps' (expected the frame rate, 60)");
  r.fps = npz.at("fps").scalar("fps");
  if (std::abs(r.fps - kNetworkFps) > 1e-6)
    fail(ErrorKind::kUnsupported,
         src + ": fps: expected 60 (the networks' rate; resample first), got " + std::to_string(r.fps));
  r.gravity = optional_vec3(npz, "gravity");
  r.first_tran = optional_vec3(npz, "first_tran");
  // Without a known first root the sequence starts from rnn6's estimate (spec §5.3).
  r.first_frame = !r.first_tran.has_value();
  if (npz.contains("first_frame")) r.first_frame = npz.at("first_frame").scalar("first_frame") != 0;
  check_frames(r);
  if (r.gravity && std::abs(r.gravity->norm() - 1.0f) > kGravityNormTolerance)
    fail(ErrorKind::kValue, src + ": gravity: expected a unit vector, got norm " + std::to_string(r.gravity->norm()));
  return r;
}

SensorRecording read_sensor_recording(const std::filesystem::path& path) {
  return read_sensor_recording(io::read_npz(path));
}

void disable_vision(SensorRecording& recording) noexcept {
  for (std::size_t i = 2; i < recording.kp2d.size(); i += 3) recording.kp2d[i] = 0.0f;
}

std::array<int, kNumConfidenceRegimes> SequenceResult::regime_counts() const noexcept {
  std::array<int, kNumConfidenceRegimes> counts{};
  for (const ConfidenceRegime r : regime) ++counts[static_cast<int>(r)];
  return counts;
}

namespace detail {

void check_recording_arrays(const SensorRecording& recording) {
  const int T = recording.frames;
  if (recording.imu_ori.size() != static_cast<std::size_t>(T) * 6 * 9 ||
      recording.imu_acc.size() != static_cast<std::size_t>(T) * 6 * 3 ||
      recording.kp2d.size() != static_cast<std::size_t>(T) * 33 * 3)
    fail(ErrorKind::kShape, recording.source + ": expected arrays of " + std::to_string(T) +
                                " frames (imu_ori T*54, imu_acc T*18, kp2d T*99 floats), got " +
                                std::to_string(recording.imu_ori.size()) + ", " + std::to_string(recording.imu_acc.size()) +
                                ", " + std::to_string(recording.kp2d.size()));
  const bool per_frame_gravity = !recording.gravity_per_frame.empty();
  if (per_frame_gravity && recording.gravity_per_frame.size() != static_cast<std::size_t>(T))
    fail(ErrorKind::kShape, recording.source + ": gravity_per_frame: expected " + std::to_string(T) + " frames, got " +
                                std::to_string(recording.gravity_per_frame.size()));
}

// Frame t of the recording's flat arrays (sizes checked by the caller).
void load_frame(const SensorRecording& r, int t, SensorFrame& frame) noexcept {
  const float* kp = r.kp2d.data();
  const float* acc = r.imu_acc.data();
  const float* ori = r.imu_ori.data();
  for (int n = 0; n < body::kNumLandmarks; ++n)
    for (int d = 0; d < 3; ++d) frame.kp2d[n][d] = kp[(t * body::kNumLandmarks + n) * 3 + d];
  for (int i = 0; i < body::kNumImus; ++i) {
    for (int d = 0; d < 3; ++d) frame.acc_camera[i][d] = acc[(t * body::kNumImus + i) * 3 + d];
    for (int k = 0; k < 9; ++k) frame.camera_R_bone[i](k / 3, k % 3) = ori[(t * body::kNumImus + i) * 9 + k];
  }
}

void start_sequence(Estimator& estimator, const SensorRecording& recording) noexcept {
  estimator.reset();
  if (recording.gravity_per_frame.empty() && recording.gravity) estimator.set_gravity(*recording.gravity);
}

void frame_setup(Estimator& estimator, const SensorRecording& recording, int t, FrameOptions& frame_options) noexcept {
  if (!recording.gravity_per_frame.empty()) estimator.set_gravity(recording.gravity_per_frame[static_cast<std::size_t>(t)]);
  frame_options.first_frame = t == 0 && recording.first_frame;
  frame_options.first_tran = t == 0 ? recording.first_tran : std::nullopt;
}

void start_result(const SensorRecording& recording, SequenceResult& out) {
  const int T = recording.frames;
  out.frames = T;
  out.fps = recording.fps;
  out.pose.assign(static_cast<std::size_t>(T) * body::kNumJoints, Mat3f::Identity());
  out.p_camera_root.assign(static_cast<std::size_t>(T), Vec3f::Zero());
  out.confidence.assign(static_cast<std::size_t>(T), 0.0f);
  out.contact.assign(static_cast<std::size_t>(T), {0.0f, 0.0f});
  out.regime.assign(static_cast<std::size_t>(T), ConfidenceRegime::kLow);
}

void store_frame(const Estimate& estimate, int t, SequenceResult& out) noexcept {
  for (int j = 0; j < body::kNumJoints; ++j) out.pose[static_cast<std::size_t>(t) * body::kNumJoints + j] = estimate.local_rotations[j];
  out.p_camera_root[t] = estimate.p_camera_root;
  out.confidence[t] = static_cast<float>(estimate.confidence);
  out.contact[t] = estimate.contact;
  out.regime[t] = estimate.branches.high   ? ConfidenceRegime::kHigh
                  : estimate.branches.lerp ? ConfidenceRegime::kLerp
                                           : ConfidenceRegime::kLow;
}

std::string frame_error(const SensorRecording& recording, int t, const Status& status) {
  return recording.source + ": frame " + std::to_string(t) + ": " + std::string(status.message());
}

}  // namespace detail

void run_sequence(Estimator& estimator, const SensorRecording& recording, SequenceResult& out,
                  const SequenceProgress& progress) {
  detail::check_recording_arrays(recording);
  detail::start_sequence(estimator, recording);
  detail::start_result(recording, out);
  const int T = recording.frames;
  SensorFrame frame;
  FrameOptions frame_options;
  Estimate estimate;
  for (int t = 0; t < T; ++t) {
    load_frame(recording, t, frame);
    detail::frame_setup(estimator, recording, t, frame_options);
    const Status status = estimator.step(frame, frame_options, estimate);
    if (!status.ok()) fail(status.kind(), detail::frame_error(recording, t, status));
    detail::store_frame(estimate, t, out);
    if (progress.report && progress.every_frames > 0 && (t + 1) % progress.every_frames == 0) progress.report(t + 1, T);
  }
}

io::NpzFile to_result_npz(const SequenceResult& result, const std::string& source) {
  const int T = result.frames;
  std::vector<float> pose(static_cast<std::size_t>(T) * body::kNumJoints * 9), tran(static_cast<std::size_t>(T) * 3),
      contact(static_cast<std::size_t>(T) * 2);
  for (std::size_t i = 0; i < result.pose.size(); ++i)
    for (int k = 0; k < 9; ++k) pose[i * 9 + static_cast<std::size_t>(k)] = result.pose[i](k / 3, k % 3);
  for (int t = 0; t < T; ++t) {
    for (int d = 0; d < 3; ++d) tran[static_cast<std::size_t>(t) * 3 + d] = result.p_camera_root[t][d];
    contact[static_cast<std::size_t>(t) * 2] = result.contact[t][0];
    contact[static_cast<std::size_t>(t) * 2 + 1] = result.contact[t][1];
  }
  io::NpzFile npz(source);
  npz.set("pose", io::NpyArray::from_f32({T, 24, 3, 3}, pose));
  npz.set("tran", io::NpyArray::from_f32({T, 3}, tran));
  npz.set("confidence", io::NpyArray::from_f32({T}, result.confidence));
  npz.set("contact", io::NpyArray::from_f32({T, 2}, contact));
  return npz;
}

ConfidenceRegime confidence_regime(double c, const EstimatorOptions& o) noexcept {
  return c >= o.conf_hi ? ConfidenceRegime::kHigh : c > o.conf_lo ? ConfidenceRegime::kLerp : ConfidenceRegime::kLow;
}

io::NpzFile to_sensor_npz(const SensorRecording& r) {
  const std::int64_t T = r.frames;
  const auto n = static_cast<std::size_t>(T);
  if (r.imu_ori.size() != n * body::kNumImus * 9 || r.imu_acc.size() != n * body::kNumImus * 3 ||
      r.kp2d.size() != n * body::kNumLandmarks * 3)
    throw Error(ErrorKind::kShape, r.source + ": expected " + std::to_string(T) + " frames of imu_ori, imu_acc and kp2d, got " +
                                       std::to_string(r.imu_ori.size()) + ", " + std::to_string(r.imu_acc.size()) + " and " +
                                       std::to_string(r.kp2d.size()) + " values");
  if (!r.gravity_per_frame.empty())
    throw Error(ErrorKind::kUnsupported, r.source + ": gravity_per_frame: the sensor file holds one gravity, got " +
                                             std::to_string(r.gravity_per_frame.size()) + " (one per frame)");
  io::NpzFile npz(r.source);
  npz.set("imu_ori", io::NpyArray::from_f32({T, body::kNumImus, 3, 3}, r.imu_ori));
  npz.set("imu_acc", io::NpyArray::from_f32({T, body::kNumImus, 3}, r.imu_acc));
  npz.set("kp2d", io::NpyArray::from_f32({T, body::kNumLandmarks, 3}, r.kp2d));
  npz.set("fps", io::NpyArray::scalar_f64(r.fps));
  npz.set("first_frame", io::NpyArray::scalar_bool(r.first_frame));
  if (r.gravity) {
    const float g[3] = {r.gravity->x(), r.gravity->y(), r.gravity->z()};
    npz.set("gravity", io::NpyArray::from_f32({3}, g));
  }
  if (r.first_tran) {
    const float f[3] = {r.first_tran->x(), r.first_tran->y(), r.first_tran->z()};
    npz.set("first_tran", io::NpyArray::from_f32({3}, f));
  }
  return npz;
}

void write_sensor_file(const std::filesystem::path& path, const SensorRecording& recording) {
  io::write_npz(path, to_sensor_npz(recording));
}

void write_result_file(const std::filesystem::path& path, const SequenceResult& result) {
  io::write_npz(path, to_result_npz(result, path.string()));
}

bool is_result_layout(const io::NpzFile& npz) noexcept { return npz.contains("pose") && npz.contains("tran"); }

SequenceResult read_result(const io::NpzFile& npz) {
  const std::string& src = npz.source();
  const io::NpyArray& pose_array = f32_array(npz, "pose", {-1, body::kNumJoints, 3, 3});
  const int T = static_cast<int>(pose_array.shape[0]);
  const std::vector<float> pose = pose_array.to_f32();
  const std::vector<float> tran = f32_array(npz, "tran", {T, 3}).to_f32();
  SequenceResult r;
  r.frames = T;
  r.fps = kNetworkFps;
  r.pose.resize(static_cast<std::size_t>(T) * body::kNumJoints);
  r.p_camera_root.resize(static_cast<std::size_t>(T));
  r.confidence.assign(static_cast<std::size_t>(T), 0.0f);
  r.contact.assign(static_cast<std::size_t>(T), {0.0f, 0.0f});
  if (npz.contains("confidence")) r.confidence = f32_array(npz, "confidence", {T}).to_f32();
  if (npz.contains("contact")) {
    const std::vector<float> c = f32_array(npz, "contact", {T, 2}).to_f32();
    for (int t = 0; t < T; ++t) r.contact[static_cast<std::size_t>(t)] = {c[2 * t], c[2 * t + 1]};
  }
  const EstimatorOptions defaults;
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < body::kNumJoints; ++j) {
      Mat3f R;
      for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = pose[(static_cast<std::size_t>(t) * body::kNumJoints + j) * 9 + k];
      if (const RotationDeviation d = rotation_deviation(R); !d.within_tolerance())
        fail(ErrorKind::kValue, src + ": pose frame " + std::to_string(t) + " joint " + std::to_string(j) +
                                    ": expected a rotation matrix (|R^T R - I| and |det - 1| <= " + tolerance_text() +
                                    "), got |R^T R - I| = " + std::to_string(d.orthogonality) +
                                    ", det = " + std::to_string(d.det));
      r.pose[static_cast<std::size_t>(t) * body::kNumJoints + j] = R;
    }
    const Vec3f p(tran[t * 3], tran[t * 3 + 1], tran[t * 3 + 2]);
    if (!p.allFinite())
      fail(ErrorKind::kValue, src + ": tran frame " + std::to_string(t) + ": expected finite values, got a NaN or inf");
    r.p_camera_root[static_cast<std::size_t>(t)] = p;
    const float c = r.confidence[static_cast<std::size_t>(t)];
    const auto& k = r.contact[static_cast<std::size_t>(t)];
    if (!std::isfinite(c) || !std::isfinite(k[0]) || !std::isfinite(k[1]))
      fail(ErrorKind::kValue, src + ": confidence or contact frame " + std::to_string(t) +
                                  ": expected finite values, got a NaN or inf");
    r.regime.push_back(confidence_regime(c, defaults));
  }
  return r;
}

}  // namespace robustcap::fusion
