// robustcap run: the online estimator over a recorded sensor file (docs/architecture.md contracts).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::cli {
namespace {

using math::Mat3f;
using math::Vec3f;

constexpr double kNetworkFps = 60.0;        // the networks were trained at 60 fps (spec §4.4)
constexpr float kRotationTolerance = 1e-3f;  // same as Estimator::validate_frame
constexpr int kProgressEvery = 600;          // frames between progress lines (10 s of data)

struct RunArgs {
  std::string sensors;
  std::string weights;
  std::string body;
  std::string output;
  std::string bvh;
  bool reproj = false;
  bool live = false;
  bool no_floor = false;
  bool no_vision = false;
  bool quiet = false;
};

[[noreturn]] void fail(ErrorKind kind, const std::string& message) { throw Error(kind, message); }

// A float32 array of shape [T, dims...] (T = -1: any), checked by name.
const io::NpyArray& f32_array(const io::NpzFile& npz, const std::string& key, std::initializer_list<std::int64_t> dims) {
  const io::NpyArray& a = npz.at_shape(key, dims);
  if (a.dtype != io::DType::kF4)
    fail(ErrorKind::kDtype, npz.source() + ": " + key + " is " + a.descr() + ", expected <f4 (float32)");
  return a;
}

// Checks every frame of the sensor arrays, naming the array, frame and entry of the first problem.
void check_frames(const std::string& src, int T, const std::vector<float>& ori, const std::vector<float>& acc,
                  const std::vector<float>& kp) {
  for (int t = 0; t < T; ++t) {
    for (int i = 0; i < 6; ++i) {
      for (int d = 0; d < 3; ++d) {
        const float v = acc[(t * 6 + i) * 3 + d];
        if (!std::isfinite(v))
          fail(ErrorKind::kValue, src + ": imu_acc frame " + std::to_string(t) + " imu " + std::to_string(i) +
                                      ": expected a finite value, got " + std::to_string(v));
      }
      Mat3f R;
      for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = ori[(t * 6 + i) * 9 + k];
      if (!R.allFinite())
        fail(ErrorKind::kValue, src + ": imu_ori frame " + std::to_string(t) + " imu " + std::to_string(i) +
                                    ": expected finite values, got a NaN or inf");
      const float orth = (R.transpose() * R - Mat3f::Identity()).cwiseAbs().maxCoeff();
      const float det = R.determinant();
      if (orth > kRotationTolerance || std::abs(det - 1.0f) > kRotationTolerance)
        fail(ErrorKind::kValue, src + ": imu_ori frame " + std::to_string(t) + " imu " + std::to_string(i) +
                                    ": expected a rotation matrix (|R^T R - I| <= 1e-3, det 1), got |R^T R - I| = " +
                                    std::to_string(orth) + ", det = " + std::to_string(det));
    }
    for (int n = 0; n < 33; ++n) {
      for (int d = 0; d < 3; ++d) {
        const float v = kp[(t * 33 + n) * 3 + d];
        if (!std::isfinite(v))
          fail(ErrorKind::kValue, src + ": kp2d frame " + std::to_string(t) + " landmark " + std::to_string(n) +
                                      ": expected a finite value, got " + std::to_string(v));
      }
      const float conf = kp[(t * 33 + n) * 3 + 2];
      if (conf < 0.0f || conf > 1.0f)
        fail(ErrorKind::kValue, src + ": kp2d frame " + std::to_string(t) + " landmark " + std::to_string(n) +
                                    ": expected a confidence in [0,1], got " + std::to_string(conf));
    }
  }
}

std::optional<Vec3f> optional_vec3(const io::NpzFile& npz, const std::string& key) {
  if (!npz.contains(key)) return std::nullopt;
  const auto v = f32_array(npz, key, {3}).to_f32();
  const Vec3f x(v[0], v[1], v[2]);
  if (!x.allFinite()) fail(ErrorKind::kValue, npz.source() + ": " + key + ": expected finite values, got a NaN or inf");
  return x;
}

int run(const RunArgs& args) {
  const io::NpzFile npz = io::read_npz(args.sensors);
  const std::string& src = npz.source();
  const io::NpyArray& ori_a = f32_array(npz, "imu_ori", {-1, 6, 3, 3});
  const int T = static_cast<int>(ori_a.shape[0]);
  if (T == 0) fail(ErrorKind::kShape, src + ": imu_ori is " + ori_a.shape_text() + ", expected at least one frame");
  const std::vector<float> ori = ori_a.to_f32();
  const std::vector<float> acc = f32_array(npz, "imu_acc", {T, 6, 3}).to_f32();
  std::vector<float> kp = f32_array(npz, "kp2d", {T, 33, 3}).to_f32();
  if (!npz.contains("fps")) fail(ErrorKind::kMissing, src + ": no array 'fps' (expected the frame rate, 60)");
  const double fps = npz.at("fps").scalar("fps");
  if (std::abs(fps - kNetworkFps) > 1e-6)
    fail(ErrorKind::kUnsupported,
         src + ": fps: expected 60 (the networks' rate; resample first), got " + std::to_string(fps));
  const std::optional<Vec3f> gravity = optional_vec3(npz, "gravity");
  const std::optional<Vec3f> first_tran = optional_vec3(npz, "first_tran");
  bool first_frame = !first_tran.has_value();
  if (npz.contains("first_frame")) first_frame = npz.at("first_frame").scalar("first_frame") != 0;
  check_frames(src, T, ori, acc, kp);
  if (args.no_vision)
    for (int t = 0; t < T; ++t)
      for (int n = 0; n < 33; ++n) kp[(t * 33 + n) * 3 + 2] = 0.0f;

  fusion::EstimatorOptions options = args.live ? fusion::EstimatorOptions::live_values() : fusion::EstimatorOptions{};
  options.use_reprojection = args.reproj;
  options.use_flat_floor = !args.no_floor;
  if (gravity) {
    if (std::abs(gravity->norm() - 1.0f) > 0.01f)
      fail(ErrorKind::kValue, src + ": gravity: expected a unit vector, got norm " + std::to_string(gravity->norm()));
    options.camera_gravity = *gravity;
  }
  const fusion::MethodWeights weights = fusion::MethodWeights::load(args.weights);
  const body::BodyModel body =
      args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  fusion::Estimator estimator(weights, body, options);

  std::vector<float> pose(static_cast<std::size_t>(T) * 24 * 9), tran(static_cast<std::size_t>(T) * 3),
      confidence(T), contact(static_cast<std::size_t>(T) * 2);
  motion::Motion motion;
  motion.fps = fps;
  if (!args.bvh.empty()) motion.resize(T);
  // The BVH world: camera axes turned Y-up (x right, y up, z toward the viewer).
  const Mat3f world_R_camera = Vec3f(1.0f, -1.0f, -1.0f).asDiagonal();

  fusion::SensorFrame frame;
  fusion::FrameOptions frame_options;
  fusion::Estimate estimate;
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < T; ++t) {
    for (int n = 0; n < 33; ++n)
      for (int d = 0; d < 3; ++d) frame.kp2d[n][d] = kp[(t * 33 + n) * 3 + d];
    for (int i = 0; i < 6; ++i) {
      for (int d = 0; d < 3; ++d) frame.acc_camera[i][d] = acc[(t * 6 + i) * 3 + d];
      for (int k = 0; k < 9; ++k) frame.R_camera_bone[i](k / 3, k % 3) = ori[(t * 6 + i) * 9 + k];
    }
    frame_options.first_frame = t == 0 && first_frame;
    frame_options.first_tran = t == 0 ? first_tran : std::nullopt;
    const Status status = estimator.step(frame, frame_options, estimate);
    if (!status.ok()) fail(status.kind(), src + ": frame " + std::to_string(t) + ": " + std::string(status.message()));
    for (int j = 0; j < 24; ++j)
      for (int k = 0; k < 9; ++k) pose[(static_cast<std::size_t>(t) * 24 + j) * 9 + k] = estimate.local_rotations[j](k / 3, k % 3);
    for (int d = 0; d < 3; ++d) tran[t * 3 + d] = estimate.p_camera_root[d];
    confidence[t] = static_cast<float>(estimate.confidence);
    contact[t * 2] = estimate.contact[0];
    contact[t * 2 + 1] = estimate.contact[1];
    if (!args.bvh.empty()) {
      Mat3f* rot = motion.frame_rotations(t);
      for (int j = 0; j < 24; ++j) rot[j] = estimate.local_rotations[j];
      rot[0] = world_R_camera * rot[0];
      motion.root_positions[t] = world_R_camera * estimate.p_camera_root;
    }
    if (!args.quiet && T > kProgressEvery && (t + 1) % kProgressEvery == 0)
      std::fprintf(stderr, "run: frame %d/%d (%.0f%%)\n", t + 1, T, 100.0 * (t + 1) / T);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  io::NpzFile result(args.output);
  result.set("pose", io::NpyArray::from_f32({T, 24, 3, 3}, pose));
  result.set("tran", io::NpyArray::from_f32({T, 3}, tran));
  result.set("confidence", io::NpyArray::from_f32({T}, confidence));
  result.set("contact", io::NpyArray::from_f32({T, 2}, contact));
  io::write_npz(args.output, result);
  if (!args.bvh.empty()) motion::save_motion(args.bvh, motion, body);
  if (!args.quiet)
    std::printf("run: %d frames -> %s (%.3f ms/frame, weights %s, body %s)\n", T, args.output.c_str(),
                1e3 * seconds / T, args.weights.c_str(), args.body.empty() ? "built-in" : args.body.c_str());
  return 0;
}

const CommandRegistration registration("run", 20, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<RunArgs>();
  app.description(
      "Run the online estimator (spec 5.4) over a recorded sensor file and write the motion.\n"
      "SENSORS.npz holds imu_ori [T,6,3,3], imu_acc [T,6,3], kp2d [T,33,3] (float32, camera frame), fps (60)\n"
      "and optionally gravity [3], first_tran [3], first_frame (docs/architecture.md). The result holds\n"
      "pose [T,24,3,3], tran [T,3], confidence [T], contact [T,2].");
  app.add_option("sensors", args->sensors, "Sensor file (.npz) to process")->required()->check(CLI::ExistingFile);
  app.add_option("--weights", args->weights,
                 "Method weights: the authors' .pt state dict or a .safetensors from import-weights")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--body", args->body,
                 "SMPL body model converted to .npz (body-default.md section 2); default: the built-in body")
      ->check(CLI::ExistingFile);
  app.add_option("-o,--output", args->output, "Result file (.npz) to write")->required();
  app.add_option("--bvh", args->bvh,
                 "Also write the motion as BVH (camera frame turned Y-up: x right, y up, z toward the camera)");
  app.add_flag("--reproj", args->reproj, "Enable the closed-form reprojection translation step (off in the paper)");
  app.add_flag("--live", args->live,
               "Live-demo settings: confidence range (0.85, 0.9), translation filter 0.01, landmark cache");
  app.add_flag("--no-floor", args->no_floor, "Disable the flat-floor correction (e.g. for a moving camera)");
  app.add_flag("--no-vision", args->no_vision,
               "Treat every keypoint confidence as 0: the IMU-only path (for comparison)");
  app.add_flag("-q,--quiet", args->quiet, "No progress or summary lines");
  return [args] { return run(*args); };
});

}  // namespace
}  // namespace robustcap::cli
