// The robustcap Python module: weights, body, the online estimator, whole-sequence runs, sensor
// synthesis and the file formats, with numpy arrays in and out (docs/python.md).
//
// Arrays cross the boundary without copies where the layout allows: float32 C-contiguous inputs
// are read in place (anything else numpy converts once), and returned arrays own the vectors the
// library filled (a py::capsule holds each one). Every robustcap::Error, and every failed Status
// of a frame, becomes robustcap.Error (a ValueError) with the library's message and its kind.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
#include "robustcap/base/status.h"
#include "robustcap/body/body_model.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/estimator_options.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"
#include "robustcap/io/tensor.h"
#include "robustcap/motion/motion.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/motion/source_skeleton.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/confidence_model.h"
#include "robustcap/synth/imu_synthesis.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"
#include "robustcap/synth/vision_failure.h"

namespace py = pybind11;
namespace fs = std::filesystem;

namespace robustcap::python {
namespace {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;
using math::Mat3f;
using math::Vec3f;

// A float32, C-contiguous array: what every input is converted to (in place when it already is).
using F32Array = py::array_t<float, py::array::c_style | py::array::forcecast>;
using U8Array = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>;
constexpr py::ssize_t kAny = -1;  // "T" in a shape

[[noreturn]] void fail(ErrorKind kind, const std::string& message) { throw Error(kind, message); }

std::string shape_text(std::initializer_list<py::ssize_t> dims) {
  std::string s = "[";
  bool first = true;
  for (const py::ssize_t d : dims) {
    if (!first) s += ",";
    s += d == kAny ? std::string("T") : std::to_string(d);
    first = false;
  }
  return s + "]";
}

std::string shape_text(const py::array& a) {
  std::vector<py::ssize_t> dims(a.shape(), a.shape() + a.ndim());
  return shape_string(dims);
}

// `obj` as float32 C-contiguous (no copy when it already is), its shape checked against `dims`
// (kAny: any length). Errors name the array: "imu_ori: expected [T,6,3,3], got [10,5,3,3]".
F32Array f32_input(py::handle obj, const std::string& what, std::initializer_list<py::ssize_t> dims) {
  if (obj.is_none()) fail(ErrorKind::kMissing, what + ": expected an array " + shape_text(dims) + ", got None");
  F32Array a = F32Array::ensure(obj);
  if (!a)
    fail(ErrorKind::kDtype, what + ": expected an array of numbers (float32) " + shape_text(dims) + ", got " +
                                Py_TYPE(obj.ptr())->tp_name);
  bool ok = a.ndim() == static_cast<py::ssize_t>(dims.size());
  py::ssize_t axis = 0;
  for (const py::ssize_t d : dims) {
    if (ok && d != kAny && a.shape(axis) != d) ok = false;
    ++axis;
  }
  if (!ok) fail(ErrorKind::kShape, what + ": expected " + shape_text(dims) + ", got " + shape_text(a));
  return a;
}

// A numpy array that owns `values` (moved, not copied): the capsule deletes the vector with the array.
template <typename T>
py::array_t<T, py::array::c_style | py::array::forcecast> owned_array(std::vector<T>&& values,
                                                                       std::vector<py::ssize_t> shape) {
  auto* holder = new std::vector<T>(std::move(values));
  const py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T, py::array::c_style | py::array::forcecast>(std::move(shape), holder->data(), owner);
}

F32Array vec3_array(const Vec3f& v) { return owned_array(std::vector<float>{v.x(), v.y(), v.z()}, {3}); }
Vec3f vec3_of(const F32Array& a) { return Vec3f(a.data()[0], a.data()[1], a.data()[2]); }

// Row-major floats of 3x3 matrices (Eigen's Mat3f is column-major).
std::vector<float> rows_of(std::span<const Mat3f> matrices) {
  std::vector<float> out(matrices.size() * 9);
  for (std::size_t i = 0; i < matrices.size(); ++i)
    for (int k = 0; k < 9; ++k) out[i * 9 + static_cast<std::size_t>(k)] = matrices[i](k / 3, k % 3);
  return out;
}
void matrices_of(const float* rows, std::size_t count, std::vector<Mat3f>& out) {
  out.resize(count);
  for (std::size_t i = 0; i < count; ++i)
    for (int k = 0; k < 9; ++k) out[i](k / 3, k % 3) = rows[i * 9 + static_cast<std::size_t>(k)];
}

// Any .npy array as numpy (dtype from its descr: "<f4", "|b1", "<U7", ...); the bytes are copied.
py::array numpy_of(const io::NpyArray& a) {
  std::vector<py::ssize_t> shape(a.shape.begin(), a.shape.end());
  py::array out(py::dtype(a.descr()), shape);
  if (!a.data.empty()) std::memcpy(out.mutable_data(), a.data.data(), a.data.size());
  return out;
}

// A numpy array as .npy (the dtypes io/npy.h writes); errors name `what`.
io::NpyArray npy_of(py::handle obj, const std::string& what) {
  const py::array a = py::array::ensure(obj, py::array::c_style);
  if (!a) fail(ErrorKind::kDtype, what + ": expected an array, got " + std::string(Py_TYPE(obj.ptr())->tp_name));
  const std::string descr = py::str(a.dtype().attr("str"));
  static const std::pair<const char*, io::DType> kFixed[] = {
      {"<f4", io::DType::kF4}, {"<f8", io::DType::kF8}, {"<i4", io::DType::kI4}, {"<i8", io::DType::kI8},
      {"|u1", io::DType::kU1}, {"|b1", io::DType::kB1}, {"|i1", io::DType::kI1}, {"<i2", io::DType::kI2},
      {"<u2", io::DType::kU2}, {"<u4", io::DType::kU4}, {"<u8", io::DType::kU8}};
  io::NpyArray out;
  bool known = false;
  for (const auto& [name, dtype] : kFixed)
    if (descr == name) out.dtype = dtype, known = true;
  if (!known && descr.rfind("<U", 0) == 0) out.dtype = io::DType::kUnicode, known = true;
  if (!known && descr.rfind("|S", 0) == 0) out.dtype = io::DType::kBytes, known = true;
  if (!known)
    fail(ErrorKind::kDtype, what + ": dtype " + descr + " cannot be written (expected f4 f8 i1-i8 u1-u8 b1 U S)");
  out.item_size = static_cast<std::size_t>(a.itemsize());
  out.shape.assign(a.shape(), a.shape() + a.ndim());
  const auto* bytes = static_cast<const std::uint8_t*>(a.data());
  out.data.assign(bytes, bytes + a.nbytes());
  return out;
}

// A mapping of state-dict names to arrays (numpy, CPU torch tensors) as float32 tensors (copied).
io::TensorMap tensor_map(py::handle tensors, const std::string& source) {
  io::TensorMap map;
  for (const py::handle item : tensors.attr("items")()) {
    const auto pair = item.cast<py::tuple>();
    const std::string name = py::str(pair[0]);
    const F32Array a = F32Array::ensure(py::object(pair[1]));
    if (!a) fail(ErrorKind::kDtype, source + ": " + name + ": expected an array of numbers");
    io::Tensor& t = map[name];
    t.shape.assign(a.shape(), a.shape() + a.ndim());
    t.values.assign(a.data(), a.data() + a.size());
  }
  return map;
}

// ---------------------------------------------------------------------------------------------
// Python-side data: numpy arrays, checked once when built.

// A sensor sequence (docs/architecture.md sensor file), camera frame, float32.
struct SensorRecording {
  std::string source = "arrays";
  double fps = fusion::kNetworkFps;
  F32Array imu_ori;  // [T,6,3,3] camera_R_bone
  F32Array imu_acc;  // [T,6,3] m/s^2
  F32Array kp2d;     // [T,33,3] z = 1 plane x, y; confidence
  std::optional<F32Array> gravity;     // [3]
  std::optional<F32Array> first_tran;  // [3] metres
  bool first_frame = true;
  std::optional<F32Array> gt_pose;  // [T,24,3,3]
  std::optional<F32Array> gt_tran;  // [T,3]
  py::dict extra;                   // every other array of the file (cam_K, image_size, seed, episodes...)

  int frames() const { return static_cast<int>(imu_ori.shape(0)); }
};

// The keys SensorRecording holds as fields; the rest of a file goes to `extra`.
bool is_field_key(const std::string& key) {
  static const char* const kKeys[] = {"imu_ori", "imu_acc", "kp2d", "fps", "gravity", "first_tran",
                                      "first_frame", "gt_pose", "gt_tran"};
  for (const char* k : kKeys)
    if (key == k) return true;
  return false;
}

SensorRecording make_recording(py::handle imu_ori, py::handle imu_acc, py::handle kp2d, double fps,
                               py::handle gravity, py::handle first_tran, std::optional<bool> first_frame,
                               py::handle gt_pose, py::handle gt_tran, std::optional<py::dict> extra,
                               std::string source) {
  SensorRecording r;
  r.source = std::move(source);
  r.imu_ori = f32_input(imu_ori, r.source + ": imu_ori", {kAny, kNumImus, 3, 3});
  const py::ssize_t T = r.imu_ori.shape(0);
  if (T == 0) fail(ErrorKind::kShape, r.source + ": imu_ori is [0,6,3,3], expected at least one frame");
  r.imu_acc = f32_input(imu_acc, r.source + ": imu_acc", {T, kNumImus, 3});
  r.kp2d = f32_input(kp2d, r.source + ": kp2d", {T, kNumLandmarks, 3});
  if (!(fps > 0)) fail(ErrorKind::kValue, r.source + ": fps: expected > 0, got " + std::to_string(fps));
  r.fps = fps;
  if (!gravity.is_none()) {
    r.gravity = f32_input(gravity, r.source + ": gravity", {3});
    const Vec3f g = vec3_of(*r.gravity);
    if (!g.allFinite() || std::abs(g.norm() - 1.0f) > 0.01f)
      fail(ErrorKind::kValue, r.source + ": gravity: expected a unit vector, got norm " + std::to_string(g.norm()));
  }
  if (!first_tran.is_none()) {
    r.first_tran = f32_input(first_tran, r.source + ": first_tran", {3});
    if (!vec3_of(*r.first_tran).allFinite())
      fail(ErrorKind::kValue, r.source + ": first_tran: expected finite values, got a NaN or inf");
  }
  // As the sensor file: without a known first root the sequence starts from rnn6's estimate.
  r.first_frame = first_frame.value_or(!r.first_tran.has_value());
  if (!gt_pose.is_none()) r.gt_pose = f32_input(gt_pose, r.source + ": gt_pose", {T, kNumJoints, 3, 3});
  if (!gt_tran.is_none()) r.gt_tran = f32_input(gt_tran, r.source + ": gt_tran", {T, 3});
  if (extra) {
    for (const auto& [k, v] : *extra) {
      const std::string key = py::str(k);
      if (is_field_key(key)) fail(ErrorKind::kUsage, r.source + ": extra['" + key + "']: a field of the recording, not an extra array");
      py::array a = py::array::ensure(v);
      if (!a) fail(ErrorKind::kDtype, r.source + ": extra['" + key + "']: expected an array");
      r.extra[k] = std::move(a);
    }
  }
  return r;
}

// A sensor archive as a recording. strict: fusion::read_sensor_recording's checks (what `robustcap
// run` accepts: fps 60, every frame valid); otherwise only the shapes (a synthesised sequence at
// another rate).
SensorRecording recording_from_npz(const io::NpzFile& npz, bool strict) {
  SensorRecording r;
  r.source = npz.source();
  if (strict) {
    fusion::SensorRecording s = fusion::read_sensor_recording(npz);
    const py::ssize_t T = s.frames;
    r.fps = s.fps;
    r.first_frame = s.first_frame;
    r.imu_ori = owned_array(std::move(s.imu_ori), {T, kNumImus, 3, 3});
    r.imu_acc = owned_array(std::move(s.imu_acc), {T, kNumImus, 3});
    r.kp2d = owned_array(std::move(s.kp2d), {T, kNumLandmarks, 3});
    if (s.gravity) r.gravity = vec3_array(*s.gravity);
    if (s.first_tran) r.first_tran = vec3_array(*s.first_tran);
  } else {
    const py::ssize_t T = npz.at_shape("imu_ori", {-1, kNumImus, 3, 3}).shape[0];
    r.imu_ori = owned_array(npz.f32("imu_ori", {T, kNumImus, 3, 3}), {T, kNumImus, 3, 3});
    r.imu_acc = owned_array(npz.f32("imu_acc", {T, kNumImus, 3}), {T, kNumImus, 3});
    r.kp2d = owned_array(npz.f32("kp2d", {T, kNumLandmarks, 3}), {T, kNumLandmarks, 3});
    r.fps = npz.at("fps").scalar("fps");
    if (npz.contains("gravity")) r.gravity = owned_array(npz.f32("gravity", {3}), {3});
    if (npz.contains("first_tran")) r.first_tran = owned_array(npz.f32("first_tran", {3}), {3});
    r.first_frame = !r.first_tran.has_value();
    if (npz.contains("first_frame")) r.first_frame = npz.at("first_frame").scalar("first_frame") != 0;
  }
  const py::ssize_t T = r.frames();
  if (npz.contains("gt_pose")) r.gt_pose = owned_array(npz.f32("gt_pose", {T, kNumJoints, 3, 3}), {T, kNumJoints, 3, 3});
  if (npz.contains("gt_tran")) r.gt_tran = owned_array(npz.f32("gt_tran", {T, 3}), {T, 3});
  for (const auto& [key, array] : npz.entries())
    if (!is_field_key(key)) r.extra[py::str(key)] = numpy_of(array);
  return r;
}

// The sensor file of a recording: fusion::to_sensor_npz's arrays, then the truth and the extras.
io::NpzFile sensor_npz(const SensorRecording& r, const std::string& source) {
  fusion::SensorRecording s;
  s.source = source;
  s.frames = r.frames();
  s.fps = r.fps;
  s.imu_ori.assign(r.imu_ori.data(), r.imu_ori.data() + r.imu_ori.size());
  s.imu_acc.assign(r.imu_acc.data(), r.imu_acc.data() + r.imu_acc.size());
  s.kp2d.assign(r.kp2d.data(), r.kp2d.data() + r.kp2d.size());
  if (r.gravity) s.gravity = vec3_of(*r.gravity);
  if (r.first_tran) s.first_tran = vec3_of(*r.first_tran);
  s.first_frame = r.first_frame;
  io::NpzFile npz = fusion::to_sensor_npz(s);
  const std::int64_t T = s.frames;
  if (r.gt_pose) npz.set("gt_pose", io::NpyArray::from_f32({T, kNumJoints, 3, 3}, {r.gt_pose->data(), static_cast<std::size_t>(r.gt_pose->size())}));
  if (r.gt_tran) npz.set("gt_tran", io::NpyArray::from_f32({T, 3}, {r.gt_tran->data(), static_cast<std::size_t>(r.gt_tran->size())}));
  for (const auto& [k, v] : r.extra) {
    const std::string key = py::str(k);
    npz.set(key, npy_of(v, source + ": extra['" + key + "']"));
  }
  return npz;
}

// What the estimator produced over a sequence: the result file's arrays and each frame's regime.
struct SequenceResult {
  double fps = fusion::kNetworkFps;
  F32Array pose;        // [T,24,3,3] local rotations, joint 0 camera_R_root
  F32Array tran;        // [T,3] root joint, camera frame, metres
  F32Array confidence;  // [T] mean landmark confidence
  F32Array contact;     // [T,2] left, right foot contact probability
  U8Array regime;       // [T] ConfidenceRegime: 0 low, 1 lerp, 2 high

  int frames() const { return static_cast<int>(pose.shape(0)); }
};

U8Array regimes_of(const float* confidence, py::ssize_t frames) {
  std::vector<std::uint8_t> regime(static_cast<std::size_t>(frames));
  const fusion::EstimatorOptions defaults;
  for (py::ssize_t t = 0; t < frames; ++t)
    regime[static_cast<std::size_t>(t)] = static_cast<std::uint8_t>(fusion::confidence_regime(confidence[t], defaults));
  return owned_array(std::move(regime), {frames});
}

SequenceResult result_from(const fusion::SequenceResult& r) {
  const py::ssize_t T = r.frames;
  SequenceResult out;
  out.fps = r.fps;
  out.pose = owned_array(rows_of(r.pose), {T, kNumJoints, 3, 3});
  std::vector<float> tran(static_cast<std::size_t>(T) * 3), contact(static_cast<std::size_t>(T) * 2);
  std::vector<std::uint8_t> regime(static_cast<std::size_t>(T));
  for (std::size_t t = 0; t < static_cast<std::size_t>(T); ++t) {
    for (int d = 0; d < 3; ++d) tran[t * 3 + d] = r.p_camera_root[t][d];
    contact[t * 2] = r.contact[t][0];
    contact[t * 2 + 1] = r.contact[t][1];
    regime[t] = static_cast<std::uint8_t>(r.regime[t]);
  }
  out.tran = owned_array(std::move(tran), {T, 3});
  out.confidence = owned_array(std::vector<float>(r.confidence), {T});
  out.contact = owned_array(std::move(contact), {T, 2});
  out.regime = owned_array(std::move(regime), {T});
  return out;
}

fusion::SequenceResult library_result(const SequenceResult& r) {
  fusion::SequenceResult out;
  const int T = r.frames();
  out.frames = T;
  out.fps = r.fps;
  matrices_of(r.pose.data(), static_cast<std::size_t>(T) * kNumJoints, out.pose);
  out.p_camera_root.resize(static_cast<std::size_t>(T));
  out.confidence.assign(r.confidence.data(), r.confidence.data() + T);
  out.contact.resize(static_cast<std::size_t>(T));
  out.regime.resize(static_cast<std::size_t>(T));
  for (int t = 0; t < T; ++t) {
    out.p_camera_root[t] = Vec3f(r.tran.data()[t * 3], r.tran.data()[t * 3 + 1], r.tran.data()[t * 3 + 2]);
    out.contact[t] = {r.contact.data()[t * 2], r.contact.data()[t * 2 + 1]};
    out.regime[t] = static_cast<fusion::ConfidenceRegime>(r.regime.data()[t]);
  }
  return out;
}

SequenceResult make_result(py::handle pose, py::handle tran, py::handle confidence, py::handle contact, double fps) {
  SequenceResult r;
  r.fps = fps;
  r.pose = f32_input(pose, "pose", {kAny, kNumJoints, 3, 3});
  const py::ssize_t T = r.pose.shape(0);
  r.tran = f32_input(tran, "tran", {T, 3});
  r.confidence = confidence.is_none() ? owned_array(std::vector<float>(static_cast<std::size_t>(T), 0.0f), {T})
                                      : f32_input(confidence, "confidence", {T});
  r.contact = contact.is_none() ? owned_array(std::vector<float>(static_cast<std::size_t>(T) * 2, 0.0f), {T, 2})
                                : f32_input(contact, "contact", {T, 2});
  r.regime = regimes_of(r.confidence.data(), T);
  return r;
}

// A motion clip of the 24-joint body (motion/motion.h): Y-up world, metres.
struct Motion {
  double fps = 60.0;
  F32Array local_rotations;  // [T,24,3,3], joint 0 = world_R_root
  F32Array root_positions;   // [T,3] root joint, world, metres
  F32Array betas;            // [B] shape coefficients (may be empty)
  std::string gender = "neutral";
  std::string source = "arrays";

  int frames() const { return static_cast<int>(local_rotations.shape(0)); }
};

Motion motion_from(motion::Motion&& m) {
  const py::ssize_t T = m.frames();
  Motion out;
  out.fps = m.fps;
  out.local_rotations = owned_array(rows_of(m.local_rotations), {T, kNumJoints, 3, 3});
  std::vector<float> root(static_cast<std::size_t>(T) * 3);
  for (std::size_t t = 0; t < static_cast<std::size_t>(T); ++t)
    for (int d = 0; d < 3; ++d) root[t * 3 + d] = m.root_positions[t][d];
  out.root_positions = owned_array(std::move(root), {T, 3});
  const auto B = static_cast<py::ssize_t>(m.betas.size());
  out.betas = owned_array(std::move(m.betas), {B});
  out.gender = std::move(m.gender);
  out.source = std::move(m.source);
  return out;
}

motion::Motion library_motion(const Motion& m) {
  motion::Motion out;
  const int T = m.frames();
  out.fps = m.fps;
  matrices_of(m.local_rotations.data(), static_cast<std::size_t>(T) * kNumJoints, out.local_rotations);
  out.root_positions.resize(static_cast<std::size_t>(T));
  for (int t = 0; t < T; ++t)
    out.root_positions[t] = Vec3f(m.root_positions.data()[t * 3], m.root_positions.data()[t * 3 + 1], m.root_positions.data()[t * 3 + 2]);
  out.betas.assign(m.betas.data(), m.betas.data() + m.betas.size());
  out.gender = m.gender;
  out.source = m.source;
  return out;
}

Motion make_motion(py::handle local_rotations, py::handle root_positions, double fps, py::handle betas,
                   std::string gender, std::string source) {
  Motion m;
  m.source = std::move(source);
  m.gender = std::move(gender);
  if (!(fps > 0)) fail(ErrorKind::kValue, m.source + ": fps: expected > 0, got " + std::to_string(fps));
  m.fps = fps;
  m.local_rotations = f32_input(local_rotations, m.source + ": local_rotations", {kAny, kNumJoints, 3, 3});
  m.root_positions = f32_input(root_positions, m.source + ": root_positions", {m.local_rotations.shape(0), 3});
  m.betas = betas.is_none() ? owned_array(std::vector<float>{}, {0}) : f32_input(betas, m.source + ": betas", {kAny});
  return m;
}

// ---------------------------------------------------------------------------------------------
// The estimator.

using WeightsPtr = std::shared_ptr<fusion::MethodWeights>;
using BodyPtr = std::shared_ptr<body::BodyModel>;

BodyPtr body_or_default(BodyPtr body) {
  return body ? std::move(body) : std::make_shared<body::BodyModel>(body::BodyModel::default_body());
}

// Where the bundled default model is: $ROBUSTCAP_DATA_DIR, else the source tree the module was
// built from (as the CLI finds it, apps/robustcap/default_model.h).
fs::path default_weights_path() {
  const fs::path model = fs::path("models") / "default.safetensors";
  if (const char* dir = std::getenv("ROBUSTCAP_DATA_DIR"); dir && *dir) return fs::path(dir) / model;
  return fs::path(ROBUSTCAP_SOURCE_DIR) / model;
}

// 'fp32', 'bf16', 'int8' (the CLI's --precision); anything else raises robustcap.Error.
nn::Precision precision_of(const std::string& text) {
  const std::optional<nn::Precision> p = nn::parse_precision(text);
  if (!p) throw Error(ErrorKind::kValue, "precision: expected 'fp32', 'bf16' or 'int8', got '" + text + "'");
  return *p;
}

// weights=None: the bundled model, loaded once and shared while any estimator holds it (the model
// is immutable; called with the GIL held, so the cache needs no lock).
WeightsPtr weights_or_default(WeightsPtr weights) {
  if (weights) return weights;
  static std::weak_ptr<fusion::MethodWeights> cached;
  static fs::path cached_path;
  const fs::path path = default_weights_path();
  if (WeightsPtr w = cached.lock(); w && path == cached_path) return w;
  auto w = std::make_shared<fusion::MethodWeights>(fusion::MethodWeights::load(path));
  cached = w;
  cached_path = path;
  return w;
}

// The per-frame copies between numpy's layout and the estimator's frame, in fusion::run_sequence's
// order; they never allocate.
void fill_frame(const float* ori, const float* acc, const float* kp, bool no_vision, fusion::SensorFrame& frame) noexcept {
  for (int n = 0; n < kNumLandmarks; ++n) {
    frame.kp2d[n][0] = kp[n * 3];
    frame.kp2d[n][1] = kp[n * 3 + 1];
    frame.kp2d[n][2] = no_vision ? 0.0f : kp[n * 3 + 2];
  }
  for (int i = 0; i < kNumImus; ++i) {
    for (int d = 0; d < 3; ++d) frame.acc_camera[i][d] = acc[i * 3 + d];
    for (int k = 0; k < 9; ++k) frame.camera_R_bone[i](k / 3, k % 3) = ori[i * 9 + k];
  }
}

void store_estimate(const fusion::Estimate& e, float* pose, float* tran, float* contact) noexcept {
  for (int j = 0; j < kNumJoints; ++j)
    for (int k = 0; k < 9; ++k) pose[j * 9 + k] = e.local_rotations[j](k / 3, k % 3);
  for (int d = 0; d < 3; ++d) tran[d] = e.p_camera_root[d];
  contact[0] = e.contact[0];
  contact[1] = e.contact[1];
}

fusion::ConfidenceRegime regime_of(const fusion::Estimate& e) noexcept {
  return e.branches.high ? fusion::ConfidenceRegime::kHigh
         : e.branches.lerp ? fusion::ConfidenceRegime::kLerp
                           : fusion::ConfidenceRegime::kLow;
}

// One frame's output, as Estimator.step returns it.
struct FrameEstimate {
  F32Array pose;     // [24,3,3]
  F32Array tran;     // [3]
  F32Array contact;  // [2]
  double confidence = 0;
  int regime = 0;
};

class Estimator {
 public:
  Estimator(WeightsPtr weights, BodyPtr body, const fusion::EstimatorOptions& options)
      : weights_(weights_or_default(std::move(weights))),
        body_(body_or_default(std::move(body))),
        estimator_(*weights_, *body_, options),
        scratch_(std::make_unique<Scratch>()) {}

  const fusion::EstimatorOptions& options() const noexcept { return estimator_.options(); }
  const WeightsPtr& weights() const noexcept { return weights_; }
  const BodyPtr& body() const noexcept { return body_; }
  void reset() noexcept { estimator_.reset(); }
  void set_gravity(py::handle gravity) { estimator_.set_gravity(vec3_of(f32_input(gravity, "gravity", {3}))); }
  F32Array gravity() const { return vec3_array(estimator_.gravity()); }
  int floor_samples() const noexcept { return estimator_.floor_samples(); }
  bool feedback_armed() const noexcept { return estimator_.feedback_armed(); }

  FrameEstimate step(py::handle imu_ori, py::handle imu_acc, py::handle kp2d, bool first_frame, py::handle first_tran) {
    const F32Array ori = f32_input(imu_ori, "imu_ori", {kNumImus, 3, 3});
    const F32Array acc = f32_input(imu_acc, "imu_acc", {kNumImus, 3});
    const F32Array kp = f32_input(kp2d, "kp2d", {kNumLandmarks, 3});
    fusion::FrameOptions frame_options;
    frame_options.first_frame = first_frame;
    if (!first_tran.is_none()) frame_options.first_tran = vec3_of(f32_input(first_tran, "first_tran", {3}));
    Scratch& s = *scratch_;
    fill_frame(ori.data(), acc.data(), kp.data(), false, s.frame);
    Status status;
    {
      py::gil_scoped_release release;
      status = estimator_.step(s.frame, frame_options, s.estimate);
    }
    status.throw_if_error();
    // The output arrays are the one allocation of a step (the C++ step itself allocates nothing).
    FrameEstimate out;
    out.pose = F32Array(std::vector<py::ssize_t>{kNumJoints, 3, 3});
    out.tran = F32Array(std::vector<py::ssize_t>{3});
    out.contact = F32Array(std::vector<py::ssize_t>{2});
    store_estimate(s.estimate, out.pose.mutable_data(), out.tran.mutable_data(), out.contact.mutable_data());
    out.confidence = s.estimate.confidence;
    out.regime = static_cast<int>(regime_of(s.estimate));
    return out;
  }

  // fusion::run_sequence over the recording's arrays in place: reset, the recording's gravity,
  // every frame stepped (first_frame / first_tran on frame 0), outputs written straight into the
  // arrays returned.
  SequenceResult run(const SensorRecording& r, bool no_vision) {
    if (std::abs(r.fps - fusion::kNetworkFps) > 1e-6)
      fail(ErrorKind::kUnsupported,
           r.source + ": fps: expected 60 (the networks' rate; resample first), got " + std::to_string(r.fps));
    const py::ssize_t T = r.frames();
    const auto n = static_cast<std::size_t>(T);
    std::vector<float> pose(n * kNumJoints * 9), tran(n * 3), confidence(n), contact(n * 2);
    std::vector<std::uint8_t> regime(n);
    const std::optional<Vec3f> gravity = r.gravity ? std::optional(vec3_of(*r.gravity)) : std::nullopt;
    // Frame 0 gets the recording's first_frame / first_tran, every later frame the defaults.
    fusion::FrameOptions first_options;
    first_options.first_frame = r.first_frame;
    if (r.first_tran) first_options.first_tran = vec3_of(*r.first_tran);
    const fusion::FrameOptions later_options;
    const float* ori = r.imu_ori.data();
    const float* acc = r.imu_acc.data();
    const float* kp = r.kp2d.data();
    Scratch& s = *scratch_;
    {
      py::gil_scoped_release release;
      estimator_.reset();
      if (gravity) estimator_.set_gravity(*gravity);
      for (std::size_t t = 0; t < n; ++t) {
        fill_frame(ori + t * kNumImus * 9, acc + t * kNumImus * 3, kp + t * kNumLandmarks * 3, no_vision, s.frame);
        const Status status = estimator_.step(s.frame, t == 0 ? first_options : later_options, s.estimate);
        if (!status.ok())
          fail(status.kind(), r.source + ": frame " + std::to_string(t) + ": " + std::string(status.message()));
        store_estimate(s.estimate, &pose[t * kNumJoints * 9], &tran[t * 3], &contact[t * 2]);
        confidence[t] = static_cast<float>(s.estimate.confidence);
        regime[t] = static_cast<std::uint8_t>(regime_of(s.estimate));
      }
    }
    SequenceResult out;
    out.fps = r.fps;
    out.pose = owned_array(std::move(pose), {T, kNumJoints, 3, 3});
    out.tran = owned_array(std::move(tran), {T, 3});
    out.confidence = owned_array(std::move(confidence), {T});
    out.contact = owned_array(std::move(contact), {T, 2});
    out.regime = owned_array(std::move(regime), {T});
    return out;
  }

 private:
  struct Scratch {  // sized once; the frame and estimate every step reuses
    fusion::SensorFrame frame;
    fusion::Estimate estimate;
  };
  WeightsPtr weights_;
  BodyPtr body_;
  fusion::Estimator estimator_;
  std::unique_ptr<Scratch> scratch_;
};

// A path argument (str or os.PathLike); anything else is a TypeError naming the argument.
fs::path path_arg(py::handle obj, const char* what, const char* expected) {
  try {
    return obj.cast<fs::path>();
  } catch (const py::cast_error&) {
    throw py::type_error(std::string(what) + ": expected " + expected + ", got " + Py_TYPE(obj.ptr())->tp_name);
  }
}

// A path or a recording, as run_sequence takes it.
SensorRecording recording_arg(py::handle sensors) {
  if (py::isinstance<SensorRecording>(sensors)) return sensors.cast<SensorRecording>();
  return recording_from_npz(io::read_npz(path_arg(sensors, "sensors", "a SensorRecording or the path of a sensor file")), true);
}

SequenceResult run_sequence(py::handle sensors, WeightsPtr weights, BodyPtr body,
                            const fusion::EstimatorOptions* options, bool no_vision) {
  const SensorRecording r = recording_arg(sensors);
  fusion::EstimatorOptions o = options ? *options : fusion::EstimatorOptions{};
  // As `robustcap run`: the recording's gravity is the estimator's from the start.
  if (r.gravity) o.camera_gravity = vec3_of(*r.gravity);
  Estimator estimator(std::move(weights), std::move(body), o);
  return estimator.run(r, no_vision);
}

// ---------------------------------------------------------------------------------------------
// Synthesis, as `robustcap synth` does it.

SensorRecording synthesize(py::handle motion_arg, BodyPtr body_arg, std::uint64_t seed, py::handle camera_arg,
                           const std::string& vision, int acc_smooth, std::optional<fs::path> confidence_bank,
                           bool first_tran, double fps) {
  const BodyPtr model = body_or_default(std::move(body_arg));
  motion::Motion m = py::isinstance<Motion>(motion_arg) ? library_motion(motion_arg.cast<const Motion&>())
                                                        : motion::load_motion(path_arg(motion_arg, "motion", "a Motion or the path of a motion file"), *model);
  if (fps > 0 && std::abs(m.fps - fps) > 1e-6) m = motion::resample(m, fps);
  if (m.frames() < 1) fail(ErrorKind::kValue, m.source + ": expected at least 1 frame, got 0");

  synth::SensorSynthesisOptions options;
  options.acceleration.smoothing = acc_smooth;
  options.write_first_tran = first_tran;
  options.validate();

  // One engine, drawn in the CLI's fixed order: camera, episodes, then the synthesis.
  std::mt19937_64 rng(seed);
  synth::Camera camera;
  if (py::isinstance<py::str>(camera_arg) && camera_arg.cast<std::string>() == "random") {
    synth::PosedSequence posed;
    synth::pose_sequence(*model, m, posed);
    camera = synth::random_camera(synth::RandomCameraOptions{}, posed.joints, posed.joints[0], rng);
  } else if (py::isinstance<py::dict>(camera_arg)) {
    const py::object to_list = py::cpp_function([](py::object o) { return o.attr("tolist")(); });
    const std::string text = py::str(py::module_::import("json").attr("dumps")(camera_arg, py::arg("default") = to_list));
    camera = synth::camera_from_json(nlohmann::json::parse(text), "camera");
  } else {
    camera = synth::load_camera_json(path_arg(camera_arg, "camera", "'random', a dict or the path of a camera JSON"));
  }
  const auto episodes = synth::failure_episodes_from_text(vision, m.frames(), m.fps, rng);
  std::optional<synth::ConfidenceBank> bank;
  if (confidence_bank) bank = synth::ConfidenceBank::load_npy(*confidence_bank);

  synth::SensorSequence sequence;
  {
    py::gil_scoped_release release;
    synth::synthesize_sensors(*model, m, camera, episodes, bank ? &*bank : nullptr, options, rng, sequence);
  }
  sequence.seed = seed;
  io::NpzFile npz = synth::to_sensor_npz(sequence);
  SensorRecording r = recording_from_npz(npz, false);
  r.source = m.source.empty() ? std::string("synthesized") : m.source;
  return r;
}

// ---------------------------------------------------------------------------------------------
// Docstrings.

constexpr const char* kModuleDoc = R"(robustcap: real-time human motion capture from six IMUs and one camera.

The C++ estimator of "Fusing Monocular Images and Sparse IMU Signals for Real-time Human Motion
Capture" (Pan et al., SIGGRAPH Asia 2023) with numpy arrays in and out.

Frames and units (docs/architecture.md): metres, seconds, m/s^2; rotation matrices act on column
vectors, a_R_b maps b-frame coordinates to the a frame, row-major [...,3,3] float32. Sensor data and
results are in the camera frame (OpenCV: x right, y down, z forward). IMU order: 0 left forearm,
1 right forearm, 2 left lower leg, 3 right lower leg, 4 head, 5 pelvis (IMU_NAMES). Joints: SMPL's 24
(JOINT_NAMES); landmarks: MediaPipe Pose's 33 (LANDMARK_NAMES). The networks run at 60 fps.

    import robustcap
    weights = robustcap.Weights("best_weights.pt")      # or .safetensors; None = the bundled model
    result = robustcap.run_sequence("sensors.npz", weights)
    result.pose   # [T,24,3,3] float32 local rotations, joint 0 = camera_R_root
    result.tran   # [T,3] float32 root joint position, camera frame, metres

Errors (files, arrays, frames) raise robustcap.Error, a ValueError whose `kind` is one of io,
format, shape, dtype, value, missing, unsupported, usage.)";

constexpr const char* kRunSequenceDoc = R"(run_sequence(sensors, weights=None, body=None, options=None, *, no_vision=False) -> SequenceResult

Runs the online estimator over a whole sequence, exactly as `robustcap run` does (a fresh
Estimator, reset, the recording's gravity, frame 0 with the recording's first_frame / first_tran).

Arguments:
  sensors    a SensorRecording, or the path of a sensor file (.npz, read as read_sensor_file does).
             imu_ori [T,6,3,3] camera_R_bone, imu_acc [T,6,3] free acceleration in m/s^2,
             kp2d [T,33,3] landmarks on the z = 1 plane (K^-1 applied) with confidence in [0,1],
             all float32 in the camera frame, at 60 fps. The arrays are read in place, not copied.
  weights    Weights (the authors' .pt or a .safetensors); None = the bundled default model.
  body       Body; None = the built-in default body.
  options    EstimatorOptions; None = the authors' evaluation settings (EstimatorOptions()).
             `robustcap run --live` is EstimatorOptions.live_values(); --reproj sets
             use_reprojection, --no-floor clears use_flat_floor. A recording's gravity replaces
             options.camera_gravity.
  no_vision  treat every keypoint confidence as 0: the IMU-only path (`run --no-vision`).

Returns a SequenceResult: pose [T,24,3,3] local rotations (joint 0 = root orientation in the
camera frame), tran [T,3] root joint position in the camera frame (metres), confidence [T] mean
landmark confidence, contact [T,2] left/right foot contact probability, regime [T] uint8 (REGIME_LOW,
REGIME_LERP, REGIME_HIGH), all float32 unless said. The GIL is released while it runs.

Raises robustcap.Error naming the source and frame for a frame the estimator rejects (non-finite
values, an orientation that is not a rotation, a confidence outside [0,1]) and for fps != 60.)";

constexpr const char* kStepDoc = R"(step(imu_ori, imu_acc, kp2d, first_frame=False, first_tran=None) -> FrameEstimate

Processes one frame (spec 5.4) and returns its estimate; the estimator keeps the stream's state.

Arguments (camera frame, float32; other dtypes and layouts are converted once):
  imu_ori      [6,3,3] camera_R_bone of the bone carrying each IMU (IMU order of IMU_NAMES)
  imu_acc      [6,3] free acceleration (gravity removed), m/s^2
  kp2d         [33,3] MediaPipe Pose landmarks: x, y on the z = 1 plane (K^-1 applied), confidence
               in [0,1]
  first_frame  treat this frame as the first of a sequence (visual branch forced, root from rnn6);
               a sensor file's frame 0 has first_frame = True unless it knows first_tran
  first_tran   [3] known root position for this frame (camera frame, metres), or None

Returns a FrameEstimate: pose [24,3,3], tran [3] (metres, camera frame), contact [2], confidence
(float, the mean landmark confidence) and regime (REGIME_LOW / LERP / HIGH). Stepping every frame of
a recording after reset() and set_gravity(recording.gravity) gives run_sequence's arrays bit for bit.

The C++ step allocates nothing; this wrapper allocates the three small output arrays per call.
Raises robustcap.Error for a bad frame (non-finite value, orientation not a rotation within 1e-3,
confidence outside [0,1]); the estimator's state is then left as it was.)";

constexpr const char* kSynthesizeDoc = R"(synthesize(motion, body=None, *, seed=0, camera="random", vision="none", acc_smooth=2, confidence_bank=None, first_tran=False, fps=60.0) -> SensorRecording

Synthesises a sensor sequence from a motion, as `robustcap synth` does (the same seed gives the
same arrays as the CLI): six virtual IMUs (orientation = global rotation of each IMU's bone, free
acceleration by second differences) and 33 MediaPipe-style 2D keypoints with confidences, all in the
frame of one camera, with the truth.

Arguments:
  motion           a motion file (.bvh, .amc with its .asf, AMASS .npz) or a Motion
  body             Body the motion is posed on; None = the built-in body
  seed             seed of every random draw (camera, vision episodes, confidences, noise)
  camera           "random" (yaw +-180, pitch +-30, roll +-5 degrees, 3-8 m in front, 1920x1080,
                   f = 1000 px), the path of a camera JSON, or a dict {K, image_size, R_cw, t_cw}
  vision           vision failures: "none", "light", "heavy" or a list such as
                   "occlude:left_arm:120-200,dark:300-360,lost:400-430,out:500-560" (END exclusive)
  acc_smooth       acceleration smoothing factor n (the authors' code: 2)
  confidence_bank  path of recorded confidences [N,33] .npy to draw from instead of the model
  first_tran       record first_tran (frame-0 root, camera frame) and first_frame = False
  fps              rate to resample the motion to (0 = keep the motion's rate)

Returns a SensorRecording with gt_pose [T,24,3,3] (local rotations, joint 0 in the camera frame),
gt_tran [T,3] (root joint, camera frame, metres) and, in `extra`, cam_K [3,3], cam_R_cw [3,3],
cam_t_cw [3], image_size [2] (width, height in pixels), seed, episodes [E] ("occlude:left_arm:120-200")
and episode_table [E,4]. write_sensor_file writes the file `robustcap synth` writes.)";

// ---------------------------------------------------------------------------------------------

void bind(py::module_& m) {
  m.doc() = kModuleDoc;
  m.attr("__version__") = ROBUSTCAP_VERSION;

  // robustcap::Error -> robustcap.Error (a ValueError) with the same message and its kind.
  // Never destroyed: the type must outlive every exception the interpreter still holds at exit.
  static auto* const error_type = new py::exception<Error>(m, "Error", PyExc_ValueError);
  error_type->doc() =
      "An input robustcap rejects (file, array, frame, option): the library's message, which names the input "
      "and says what was expected. `kind`: io, format, shape, dtype, value, missing, unsupported or usage.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      // The type called as a Python class (py::exception's own operator() only sets the error).
      py::object instance = py::reinterpret_borrow<py::object>(error_type->ptr())(e.what());
      instance.attr("kind") = std::string(to_string(e.kind()));
      PyErr_SetObject(error_type->ptr(), instance.ptr());
    }
  });

  m.attr("NETWORK_FPS") = fusion::kNetworkFps;
  m.attr("NUM_JOINTS") = kNumJoints;
  m.attr("NUM_IMUS") = kNumImus;
  m.attr("NUM_LANDMARKS") = kNumLandmarks;
  m.attr("REGIME_LOW") = static_cast<int>(fusion::ConfidenceRegime::kLow);
  m.attr("REGIME_LERP") = static_cast<int>(fusion::ConfidenceRegime::kLerp);
  m.attr("REGIME_HIGH") = static_cast<int>(fusion::ConfidenceRegime::kHigh);
  {
    py::list joints, imus, landmarks;
    for (int j = 0; j < kNumJoints; ++j) joints.append(std::string(body::joint_name(j)));
    for (int i = 0; i < kNumImus; ++i) imus.append(std::string(body::imu_name(i)));
    for (int n = 0; n < kNumLandmarks; ++n) landmarks.append(std::string(body::landmark_name(n)));
    m.attr("JOINT_NAMES") = py::tuple(joints);
    m.attr("IMU_NAMES") = py::tuple(imus);
    m.attr("LANDMARK_NAMES") = py::tuple(landmarks);
  }

  // --- Weights -------------------------------------------------------------------------------
  py::class_<fusion::MethodWeights, WeightsPtr>(m, "Weights",
      "The six networks of the method, loaded once and shared read-only by every Estimator. Widths are read "
      "from the tensor shapes, so the paper's checkpoint and reduced-width weights load alike.")
      .def(py::init([](const fs::path& path, const std::optional<std::string>& precision) {
             const fusion::MethodWeights loaded = fusion::MethodWeights::load(path);
             const nn::Precision p = precision ? precision_of(*precision) : loaded.stored_precision();
             return std::make_shared<fusion::MethodWeights>(loaded.with_precision(p));
           }),
           py::arg("path"), py::arg("precision") = py::none(),
           "Weights(path, precision=None): the authors' PyTorch state dict (.pt, e.g. best_weights.pt) or a "
           ".safetensors (robustcap import-weights / train), chosen by the extension, with the networks at "
           "`precision` ('fp32', 'bf16' or 'int8', as the CLI's --precision; None: the file's, fp32 for most). "
           "Raises robustcap.Error listing every missing, extra or misshaped tensor.")
      .def(
          "with_precision",
          [](const fusion::MethodWeights& w, const std::string& precision) {
            return std::make_shared<fusion::MethodWeights>(w.with_precision(precision_of(precision)));
          },
          py::arg("precision"),
          "The same networks at 'bf16' or 'int8' (converted once, here); from fp32 weights only.")
      .def_property_readonly(
          "precision", [](const fusion::MethodWeights& w) { return std::string(nn::to_string(w.precision())); },
          "'fp32', 'bf16' or 'int8': the arithmetic the networks run")
      .def_static(
          "from_tensors",
          [](py::handle tensors, const std::string& source) {
            return std::make_shared<fusion::MethodWeights>(fusion::MethodWeights::from_tensors(tensor_map(tensors, source), source));
          },
          py::arg("tensors"), py::arg("source") = "tensors",
          "Weights from a mapping of the authors' state-dict names ('rnn2.linear1.weight', ...) to arrays (numpy, "
          "or CPU torch tensors: anything numpy converts), copied as float32. Raises robustcap.Error as Weights(path).")
      .def_static(
          "check",
          [](py::handle tensors) {
            return fusion::MethodWeights::check(tensor_map(tensors, "tensors"));
          },
          py::arg("tensors"), "The problems of a tensor mapping (names, shapes), one per line; '' when it is valid.")
      .def_property_readonly("source", &fusion::MethodWeights::source, "the file (or name) the weights came from")
      .def_property_readonly("parameter_count", &fusion::MethodWeights::parameter_count, "number of parameters")
      .def_property_readonly("step_bytes", &fusion::MethodWeights::step_bytes,
                             "weight bytes one estimator step reads (the memory-traffic floor of a step)")
      .def_property_readonly(
          "widths",
          [](const fusion::MethodWeights& w) {
            py::dict d;
            for (int i = 0; i < fusion::kNumNets; ++i)
              d[py::str(std::string(fusion::net_name(static_cast<fusion::Net>(i))))] = w.width(static_cast<fusion::Net>(i));
            return d;
          },
          "hidden width of each network: {'rnn2': H, 'rnn3': H, ...}")
      .def("__repr__", [](const fusion::MethodWeights& w) {
        return "<robustcap.Weights " + w.source() + ", " + std::to_string(w.parameter_count()) + " parameters, " +
               std::string(nn::to_string(w.precision())) + ">";
      });
  m.def("default_weights_path", &default_weights_path,
        "Path of the bundled default model (models/default.safetensors): under $ROBUSTCAP_DATA_DIR when set, else "
        "in the source tree the module was built from. What weights=None loads.");

  // --- Body ----------------------------------------------------------------------------------
  py::class_<body::BodyModel, BodyPtr>(m, "Body",
      "The immutable body: rest skeleton (24 SMPL joints, root-relative, SMPL's frame: Y up, +X the subject's left, "
      "+Z forward, metres), IMU and landmark sites, and an optional SMPL mesh. Shared read-only by every estimator.")
      .def_static("default", [] { return std::make_shared<body::BodyModel>(body::BodyModel::default_body()); },
                  "The built-in body: SMPL's mean-shape rest skeleton with the sites of docs/body-sites.md (no mesh).")
      .def_static(
          "load_smpl",
          [](const fs::path& path, py::handle betas) {
            std::vector<float> b;
            if (!betas.is_none()) {
              const F32Array a = f32_input(betas, "betas", {kAny});
              b.assign(a.data(), a.data() + a.size());
            }
            return std::make_shared<body::BodyModel>(body::BodyModel::load_smpl_npz(path, b));
          },
          py::arg("path"), py::arg("betas") = py::none(),
          "The user's SMPL model converted to .npz (docs/smpl-model.md); betas [B] (B up to the model's shape "
          "components) shape it, None = the mean shape. Raises robustcap.Error naming the file and entry.")
      .def_property_readonly("name", &body::BodyModel::name)
      .def_property_readonly("has_mesh", &body::BodyModel::has_mesh)
      .def_property_readonly("vertex_count", [](const body::BodyModel& b) { return b.rest_vertices().size(); })
      .def_property_readonly("height", &body::BodyModel::height,
                             "head joint to the lower foot joint in the rest pose, metres")
      .def_property_readonly("leg_length", &body::BodyModel::leg_length, "hip-knee-ankle-foot, rest pose, metres")
      .def_property_readonly(
          "rest_joints",
          [](const body::BodyModel& b) {
            std::vector<float> v;
            for (const Vec3f& p : b.rest_joints()) v.insert(v.end(), {p.x(), p.y(), p.z()});
            return owned_array(std::move(v), {kNumJoints, 3});
          },
          "[24,3] root-relative rest joint positions, metres (a copy)")
      .def_property_readonly(
          "pelvis_offset", [](const body::BodyModel& b) { return vec3_array(b.pelvis_offset()); },
          "[3] rest joint 0 before centring: SMPL trans + pelvis_offset = root joint position, metres")
      .def("__repr__", [](const body::BodyModel& b) {
        return "<robustcap.Body " + b.name() + (b.has_mesh() ? ", mesh" : ", no mesh") + ">";
      });

  // --- EstimatorOptions ----------------------------------------------------------------------
  py::class_<fusion::EstimatorOptions> options(m, "EstimatorOptions",
      "Options of the online estimator (spec 5.1); the defaults are the authors' evaluation settings. "
      "EstimatorOptions(**fields) sets any of the fields below; validate() checks them.");
  options
      .def(py::init([](const py::kwargs& fields) {
             py::object o = py::cast(fusion::EstimatorOptions{});
             for (const auto& [key, value] : fields) {
               if (!py::hasattr(o, key))
                 fail(ErrorKind::kUsage, "EstimatorOptions: no option '" + std::string(py::str(key)) + "'");
               o.attr(key) = value;
             }
             return o.cast<fusion::EstimatorOptions>();
           }),
           "EstimatorOptions(**fields), e.g. EstimatorOptions(use_reprojection=True, use_flat_floor=False).")
      .def_static("live_values", &fusion::EstimatorOptions::live_values,
                  "The live-demo values (spec 5.5): confidence range (0.85, 0.9), translation filter 0.01, live mode "
                  "on (`robustcap run --live`).")
      .def("validate", &fusion::EstimatorOptions::validate, "Raises robustcap.Error naming the first offending field.")
      .def_readwrite("conf_lo", &fusion::EstimatorOptions::conf_lo,
                     "above this mean landmark confidence the visual branch runs (0 <= conf_lo < conf_hi)")
      .def_readwrite("conf_hi", &fusion::EstimatorOptions::conf_hi,
                     "at or above this confidence vision replaces the inertial joints (<= 1)")
      .def_readwrite("contact_threshold", &fusion::EstimatorOptions::contact_threshold,
                     "a foot is in contact above this probability, in (0,1)")
      .def_readwrite("use_flat_floor", &fusion::EstimatorOptions::use_flat_floor,
                     "flat-floor correction of the root height (off for a moving camera)")
      .def_readwrite("use_reprojection", &fusion::EstimatorOptions::use_reprojection,
                     "closed-form reprojection translation step (off in the paper)")
      .def_readwrite("reprojection_smooth", &fusion::EstimatorOptions::reprojection_smooth,
                     "regulariser of the reprojection step, > 0")
      .def_readwrite("use_vision_updater", &fusion::EstimatorOptions::use_vision_updater,
                     "feed rnn4/rnn6 synthetic landmarks while vision is unusable")
      .def_readwrite("use_imu_updater", &fusion::EstimatorOptions::use_imu_updater,
                     "replace rnn2's state by init_net(visual joints) on the first confident frame")
      .def_readwrite("live", &fusion::EstimatorOptions::live, "live mode: synthetic landmarks cached between updates")
      .def_readwrite("live_update_frequency", &fusion::EstimatorOptions::live_update_frequency,
                     "frames between two landmark recomputations in live mode, >= 0")
      .def_readwrite("translation_filter", &fusion::EstimatorOptions::translation_filter,
                     "weight of the blend toward the visual root per confident frame, >= 0")
      .def_readwrite("distance_threshold_m", &fusion::EstimatorOptions::distance_threshold_m,
                     "jump to the visual root when it is farther than this, metres")
      .def_readwrite("height_tolerance_m", &fusion::EstimatorOptions::height_tolerance_m,
                     "a foot within this distance of the floor is snapped onto it, metres")
      .def_property(
          "camera_gravity", [](const fusion::EstimatorOptions& o) { return vec3_array(o.camera_gravity); },
          [](fusion::EstimatorOptions& o, py::handle g) { o.camera_gravity = vec3_of(f32_input(g, "camera_gravity", {3})); },
          "[3] unit 'down' in the camera frame until set_gravity (a recording's gravity replaces it)")
      .def("__repr__", [](const fusion::EstimatorOptions& o) {
        return "<robustcap.EstimatorOptions conf " + std::to_string(o.conf_lo) + ".." + std::to_string(o.conf_hi) +
               (o.live ? ", live" : "") + (o.use_reprojection ? ", reprojection" : "") +
               (o.use_flat_floor ? "" : ", no floor") + ">";
      });

  // --- SensorRecording -----------------------------------------------------------------------
  py::class_<SensorRecording>(m, "SensorRecording",
      "A sensor sequence (the sensor file of docs/architecture.md), camera frame, float32 numpy arrays. The arrays "
      "are the recording's own (not copies): change them in place, or build a new recording.")
      .def(py::init(&make_recording), py::arg("imu_ori"), py::arg("imu_acc"), py::arg("kp2d"), py::kw_only(),
           py::arg("fps") = fusion::kNetworkFps, py::arg("gravity") = py::none(), py::arg("first_tran") = py::none(),
           py::arg("first_frame") = py::none(), py::arg("gt_pose") = py::none(), py::arg("gt_tran") = py::none(),
           py::arg("extra") = py::none(), py::arg("source") = "arrays",
           R"(SensorRecording(imu_ori, imu_acc, kp2d, *, fps=60, gravity=None, first_tran=None, first_frame=None, gt_pose=None, gt_tran=None, extra=None, source="arrays")

imu_ori [T,6,3,3] camera_R_bone of each IMU's bone; imu_acc [T,6,3] free acceleration, m/s^2;
kp2d [T,33,3] landmarks (x, y on the z = 1 plane, confidence in [0,1]); gravity [3] unit "down" in the
camera frame; first_tran [3] known frame-0 root (metres); first_frame: treat frame 0 as a sequence
start (default: True unless first_tran is given); gt_pose [T,24,3,3], gt_tran [T,3] optional truth;
extra: other arrays to keep and write (cam_K, image_size, ...). float32 C-contiguous arrays are kept
as they are (no copy); others are converted once. Shapes are checked (robustcap.Error), values when
the estimator runs.)")
      .def_property_readonly("frames", &SensorRecording::frames, "T")
      .def("__len__", &SensorRecording::frames)
      .def_readonly("source", &SensorRecording::source, "file (or name) the arrays came from, for messages")
      .def_readonly("fps", &SensorRecording::fps, "frames per second (the estimator needs 60)")
      .def_readonly("imu_ori", &SensorRecording::imu_ori, "[T,6,3,3] float32 camera_R_bone")
      .def_readonly("imu_acc", &SensorRecording::imu_acc, "[T,6,3] float32 free acceleration, m/s^2, camera frame")
      .def_readonly("kp2d", &SensorRecording::kp2d, "[T,33,3] float32: x, y on the z = 1 plane, confidence")
      .def_readonly("gravity", &SensorRecording::gravity, "[3] float32 unit down in the camera frame, or None")
      .def_readonly("first_tran", &SensorRecording::first_tran, "[3] float32 frame-0 root position (m), or None")
      .def_readonly("first_frame", &SensorRecording::first_frame, "frame 0 starts a sequence")
      .def_readonly("gt_pose", &SensorRecording::gt_pose, "[T,24,3,3] float32 true local rotations, or None")
      .def_readonly("gt_tran", &SensorRecording::gt_tran, "[T,3] float32 true root joint position (m), or None")
      .def_readonly("extra", &SensorRecording::extra, "dict of the file's other arrays (cam_K, image_size, seed, ...)")
      .def("__repr__", [](const SensorRecording& r) {
        return "<robustcap.SensorRecording " + r.source + ", " + std::to_string(r.frames()) + " frames at " +
               std::to_string(r.fps) + " fps" + (r.gt_pose ? ", with truth" : "") + ">";
      });
  m.def(
      "read_sensor_file", [](const fs::path& path) { return recording_from_npz(io::read_npz(path), true); },
      py::arg("path"),
      "read_sensor_file(path) -> SensorRecording\n\nReads a sensor file (.npz) with fusion::read_sensor_recording's "
      "checks, as `robustcap run` does: imu_ori [T,6,3,3], imu_acc [T,6,3], kp2d [T,33,3] float32, fps 60, optional "
      "gravity, first_tran, first_frame; every frame valid. gt_pose / gt_tran when present; every other array goes to "
      "`extra`. Raises robustcap.Error naming the file, array, frame and entry.");
  m.def(
      "write_sensor_file",
      [](const fs::path& path, const SensorRecording& r) { io::write_npz(path, sensor_npz(r, path.string())); },
      py::arg("path"), py::arg("recording"),
      "write_sensor_file(path, recording)\n\nWrites the sensor file (fusion::to_sensor_npz: imu_ori, imu_acc, kp2d, "
      "fps, first_frame, gravity and first_tran when known), then gt_pose / gt_tran and the `extra` arrays. "
      "read_sensor_file reads it back bit for bit.");

  // --- SequenceResult ------------------------------------------------------------------------
  py::class_<SequenceResult>(m, "SequenceResult",
      "The estimator's output over a sequence (the result file of docs/architecture.md); numpy arrays that own "
      "their memory.")
      .def(py::init(&make_result), py::arg("pose"), py::arg("tran"), py::arg("confidence") = py::none(),
           py::arg("contact") = py::none(), py::arg("fps") = fusion::kNetworkFps,
           "SequenceResult(pose, tran, confidence=None, contact=None, fps=60): pose [T,24,3,3], tran [T,3], "
           "confidence [T] (default 0), contact [T,2] (default 0); regime follows from the confidence with the "
           "default thresholds.")
      .def_property_readonly("frames", &SequenceResult::frames, "T")
      .def("__len__", &SequenceResult::frames)
      .def_readonly("fps", &SequenceResult::fps)
      .def_readonly("pose", &SequenceResult::pose,
                    "[T,24,3,3] float32 local joint rotations (SMPL order); joint 0 = camera_R_root")
      .def_readonly("tran", &SequenceResult::tran, "[T,3] float32 root (pelvis joint) position, camera frame, metres")
      .def_readonly("confidence", &SequenceResult::confidence, "[T] float32 mean landmark confidence")
      .def_readonly("contact", &SequenceResult::contact, "[T,2] float32 left, right foot contact probability")
      .def_readonly("regime", &SequenceResult::regime, "[T] uint8 REGIME_LOW (0), REGIME_LERP (1), REGIME_HIGH (2)")
      .def(
          "regime_counts",
          [](const SequenceResult& r) {
            std::array<int, fusion::kNumConfidenceRegimes> counts{};
            for (py::ssize_t t = 0; t < r.regime.size(); ++t) ++counts[r.regime.data()[t]];
            py::dict d;
            d["low"] = counts[0];
            d["lerp"] = counts[1];
            d["high"] = counts[2];
            return d;
          },
          "frames per confidence regime: {'low': n, 'lerp': n, 'high': n}")
      .def("__repr__", [](const SequenceResult& r) {
        return "<robustcap.SequenceResult " + std::to_string(r.frames()) + " frames>";
      });
  m.def(
      "read_result_file",
      [](const fs::path& path) { return result_from(fusion::read_result(io::read_npz(path))); }, py::arg("path"),
      "read_result_file(path) -> SequenceResult\n\nReads a result file (fusion::read_result): pose [T,24,3,3] and "
      "tran [T,3] float32 required, confidence [T] and contact [T,2] when present (else 0); rotations within 1e-3, "
      "values finite. Raises robustcap.Error naming the file, array, frame and joint.");
  m.def(
      "write_result_file",
      [](const fs::path& path, const SequenceResult& r) { fusion::write_result_file(path, library_result(r)); },
      py::arg("path"), py::arg("result"),
      "write_result_file(path, result)\n\nWrites the result file (fusion::write_result_file): pose [T,24,3,3], tran "
      "[T,3], confidence [T], contact [T,2], float32 - what `robustcap run -o` writes.");

  // --- Estimator -----------------------------------------------------------------------------
  py::class_<FrameEstimate>(m, "FrameEstimate", "One frame's output of Estimator.step.")
      .def_readonly("pose", &FrameEstimate::pose, "[24,3,3] float32 local rotations; joint 0 = camera_R_root")
      .def_readonly("tran", &FrameEstimate::tran, "[3] float32 root joint position, camera frame, metres")
      .def_readonly("contact", &FrameEstimate::contact, "[2] float32 left, right foot contact probability")
      .def_readonly("confidence", &FrameEstimate::confidence, "mean landmark confidence (float64)")
      .def_readonly("regime", &FrameEstimate::regime, "REGIME_LOW, REGIME_LERP or REGIME_HIGH");

  py::class_<Estimator>(m, "Estimator",
      "The online estimator, one per stream: the per-stream state (six LSTM states, feet, root, floor samples) "
      "over shared weights and body, which it keeps alive. step and run_sequence release the GIL, so estimators "
      "in different threads run in parallel; one Estimator must not be used by two threads at once.")
      .def(py::init([](WeightsPtr w, BodyPtr b, const fusion::EstimatorOptions* o) {
             return std::make_unique<Estimator>(std::move(w), std::move(b), o ? *o : fusion::EstimatorOptions{});
           }),
           py::arg("weights") = py::none(), py::arg("body") = py::none(), py::arg("options") = py::none(),
           "Estimator(weights=None, body=None, options=None): None = the bundled model, the built-in body, the "
           "default options. Starts reset, with options.camera_gravity.")
      .def("reset", &Estimator::reset,
           "Starts a new sequence: LSTM states zero, no previous feet or root, no floor samples, feedback armed "
           "(the live-mode counter and cache are kept, as in the original).")
      .def("set_gravity", &Estimator::set_gravity, py::arg("gravity"),
           "set_gravity(gravity): unit 'down' [3] in the camera frame, e.g. camera_R_world @ (0, -1, 0); used as given.")
      .def_property_readonly("gravity", &Estimator::gravity, "[3] the gravity in use (camera frame)")
      .def_property_readonly("options", &Estimator::options)
      .def_property_readonly("weights", &Estimator::weights)
      .def_property_readonly("body", &Estimator::body)
      .def_property_readonly("floor_samples", &Estimator::floor_samples, "floor samples collected so far")
      .def_property_readonly("feedback_armed", &Estimator::feedback_armed, "whether the rnn2 feedback is still armed")
      .def("step", &Estimator::step, py::arg("imu_ori"), py::arg("imu_acc"), py::arg("kp2d"),
           py::arg("first_frame") = false, py::arg("first_tran") = py::none(), kStepDoc)
      .def(
          "run_sequence",
          [](Estimator& e, py::handle sensors, bool no_vision) { return e.run(recording_arg(sensors), no_vision); },
          py::arg("sensors"), py::arg("no_vision") = false,
          "run_sequence(sensors, no_vision=False) -> SequenceResult\n\nsensors: a SensorRecording or a sensor file's "
          "path. Reset, the recording's gravity (when it has one), then every frame stepped, as the module's "
          "run_sequence (which see) does on a fresh estimator; a recording without gravity runs with the estimator's "
          "current gravity.");
  m.def("run_sequence", &run_sequence, py::arg("sensors"), py::arg("weights") = py::none(),
        py::arg("body") = py::none(), py::arg("options") = py::none(), py::kw_only(), py::arg("no_vision") = false,
        kRunSequenceDoc);

  // --- Motion --------------------------------------------------------------------------------
  py::class_<Motion>(m, "Motion",
      "A motion clip of the 24-joint body: local rotations (joint 0 = root orientation in the world) and the "
      "world position of the root joint; Y-up world, metres.")
      .def(py::init(&make_motion), py::arg("local_rotations"), py::arg("root_positions"), py::arg("fps") = 60.0,
           py::arg("betas") = py::none(), py::arg("gender") = "neutral", py::arg("source") = "arrays",
           "Motion(local_rotations [T,24,3,3], root_positions [T,3], fps=60, betas=None, gender='neutral')")
      .def_property_readonly("frames", &Motion::frames, "T")
      .def("__len__", &Motion::frames)
      .def_readonly("fps", &Motion::fps)
      .def_readonly("local_rotations", &Motion::local_rotations, "[T,24,3,3] float32 parent_R_joint; joint 0 world_R_root")
      .def_readonly("root_positions", &Motion::root_positions, "[T,3] float32 root joint, world (Y up), metres")
      .def_readonly("betas", &Motion::betas, "[B] float32 shape coefficients the motion was captured with")
      .def_readonly("gender", &Motion::gender)
      .def_readonly("source", &Motion::source)
      .def("__repr__", [](const Motion& mo) {
        return "<robustcap.Motion " + mo.source + ", " + std::to_string(mo.frames()) + " frames at " +
               std::to_string(mo.fps) + " fps>";
      });
  m.def(
      "load_motion",
      [](const fs::path& path, BodyPtr body, const std::string& unit, bool keep_rest_frame) {
        motion::LoadOptions options;
        if (!motion::parse_length_unit(unit, options.unit))
          fail(ErrorKind::kUsage, "unit: expected metres, cm, mm, inches, cmu or auto, got '" + unit + "'");
        options.keep_rest_frame = keep_rest_frame;
        return motion_from(motion::load_motion(path, *body_or_default(std::move(body)), options));
      },
      py::arg("path"), py::arg("body") = py::none(), py::arg("unit") = "auto", py::arg("keep_rest_frame") = false,
      "load_motion(path, body=None, unit='auto', keep_rest_frame=False) -> Motion\n\nReads a motion file by extension "
      "(motion/motion_file.h): .bvh (any supported flavour, retargeted onto the body), .amc (with its .asf), AMASS "
      ".npz. unit: the source length unit (auto, metres, cm, mm, inches, cmu). Keeps the file's frame rate.");
  m.def(
      "save_motion",
      [](const fs::path& path, const Motion& mo, BodyPtr body) {
        motion::save_motion(path, library_motion(mo), *body_or_default(std::move(body)));
      },
      py::arg("path"), py::arg("motion"), py::arg("body") = py::none(),
      "save_motion(path, motion, body=None)\n\nWrites by extension: .bvh (the 24-joint body, Y up) or .npz (AMASS "
      "layout, Z up).");
  m.def(
      "resample_motion", [](const Motion& mo, double fps) { return motion_from(motion::resample(library_motion(mo), fps)); },
      py::arg("motion"), py::arg("fps"),
      "resample_motion(motion, fps) -> Motion: rotations by slerp, root by lerp, duration kept.");
  m.def(
      "walking_motion",
      [](int frames, double fps) {
        synth::WalkOptions walk;
        walk.frames = frames;
        walk.fps = fps;
        return motion_from(synth::make_walking_motion(walk));
      },
      py::arg("frames") = 600, py::arg("fps") = 60.0,
      "walking_motion(frames=600, fps=60) -> Motion: the procedural turning walk of `robustcap synth --procedural walk`.");
  m.def("synthesize", &synthesize, py::arg("motion"), py::arg("body") = py::none(), py::kw_only(),
        py::arg("seed") = 0, py::arg("camera") = "random", py::arg("vision") = "none", py::arg("acc_smooth") = 2,
        py::arg("confidence_bank") = py::none(), py::arg("first_tran") = false, py::arg("fps") = 60.0, kSynthesizeDoc);
}

}  // namespace
}  // namespace robustcap::python

PYBIND11_MODULE(robustcap, m) { robustcap::python::bind(m); }
