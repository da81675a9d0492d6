#pragma once
// A whole recorded sequence through the estimator: the sensor file (docs/architecture.md contract)
// read and checked into frames, an Estimator stepped over them, and the result arrays collected and
// written as the result file. `robustcap run`, `robustcap demo` and the evaluation code share this,
// so every entry point rejects the same inputs with the same messages.
//
// Whole-sequence, offline code: it allocates its arrays once per sequence (not per frame) and
// throws robustcap::Error; the per-frame work inside stays in Estimator::step, which does neither.
#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "robustcap/fusion/estimator.h"
#include "robustcap/io/npy.h"
#include "robustcap/nn/method_constants.h"

namespace robustcap::fusion {

inline constexpr double kNetworkFps = nn::method::kNetworkFps;  // the networks were trained at 60 fps (spec §4.4)

// A sensor sequence in the camera frame, frame-major, as float32 like the file.
struct SensorRecording {
  std::string source;              // file (or name) the arrays came from, for messages
  int frames = 0;
  double fps = kNetworkFps;
  std::vector<float> imu_ori;      // frames * 6 * 9: camera_R_bone, row-major
  std::vector<float> imu_acc;      // frames * 6 * 3: free acceleration, m/s^2
  std::vector<float> kp2d;         // frames * 33 * 3: (x, y) on the z = 1 plane, confidence
  std::optional<Vec3f> gravity;    // unit "down" in the camera frame, when the file has it
  // Unit "down" in the camera frame per frame (`frames` entries), for a camera that moves (the
  // authors' test sets): set before each frame's step, in place of `gravity`. Not part of the sensor
  // file; empty for what read_sensor_recording reads.
  std::vector<Vec3f> gravity_per_frame;
  std::optional<Vec3f> first_tran; // frame-0 root position (camera frame, m), when known
  bool first_frame = true;         // treat frame 0 as a sequence start (spec §5.3)
};

// Reads imu_ori [T,6,3,3], imu_acc [T,6,3], kp2d [T,33,3] (float32), fps (must be 60) and the
// optional gravity [3] (unit within 0.01), first_tran [3], first_frame; checks every frame with
// check_sensor_frame (the estimator's check: finite values, rotations within kRotationTolerance,
// confidences in [0, 1]). Throws robustcap::Error naming the file, array, frame and entry:
// "s.npz: imu_ori frame 3 imu 2: expected a rotation matrix ..., got ...".
SensorRecording read_sensor_recording(const io::NpzFile& npz);
SensorRecording read_sensor_recording(const std::filesystem::path& path);

// The sensor file of a recording: imu_ori, imu_acc, kp2d (float32), fps, first_frame, and gravity
// and first_tran when known; what read_sensor_recording reads back bit for bit. Throws
// robustcap::Error(kShape) when the arrays do not hold `frames` frames, (kUnsupported) when the
// recording has gravity_per_frame (the file holds one gravity), (kIo) when it cannot write.
io::NpzFile to_sensor_npz(const SensorRecording& recording);
void write_sensor_file(const std::filesystem::path& path, const SensorRecording& recording);

// Every keypoint confidence set to 0: the IMU-only path the paper compares against.
void disable_vision(SensorRecording& recording) noexcept;

// Which confidence regime a frame ran in (spec §5.4 steps 5-6).
enum class ConfidenceRegime : std::uint8_t {
  kLow,   // c <= conf_lo: inertial joints only
  kLerp,  // conf_lo < c < conf_hi: the two lerped
  kHigh,  // c >= conf_hi: vision joints
};
inline constexpr int kNumConfidenceRegimes = 3;
// The regime a mean landmark confidence falls in with the options' thresholds (default: the paper's).
ConfidenceRegime confidence_regime(double confidence, const EstimatorOptions& options = {}) noexcept;

// The estimator's output over a sequence: the result-file arrays plus the regime of every frame.
struct SequenceResult {
  int frames = 0;
  double fps = kNetworkFps;
  std::vector<Mat3f> pose;                        // frames * 24 local rotations, joint 0 camera_R_root
  std::vector<Vec3f> p_camera_root;               // frames: root joint position, metres
  std::vector<float> confidence;                  // frames: mean landmark confidence
  std::vector<std::array<float, kNumFeet>> contact;  // frames: left, right foot contact probability
  std::vector<ConfidenceRegime> regime;           // frames

  // Frames per regime, indexed by ConfidenceRegime.
  std::array<int, kNumConfidenceRegimes> regime_counts() const noexcept;
};

// Called after every `every_frames` frames with (frames done, total); may be empty.
struct SequenceProgress {
  int every_frames = 600;
  std::function<void(int done, int total)> report;
};

// Resets `estimator` (and sets the recording's gravity when it has one, or each frame's gravity
// before its step when gravity_per_frame is given), steps it over every frame and fills `out`.
// Throws robustcap::Error naming the source and frame when a frame is rejected, (kShape) when the
// arrays or gravity_per_frame do not hold `frames` frames.
void run_sequence(Estimator& estimator, const SensorRecording& recording, SequenceResult& out,
                  const SequenceProgress& progress = {});

// The result file: pose [T,24,3,3], tran [T,3], confidence [T], contact [T,2] (float32).
io::NpzFile to_result_npz(const SequenceResult& result, const std::string& source);
void write_result_file(const std::filesystem::path& path, const SequenceResult& result);

// Whether the archive has the result file's two motion arrays, pose and tran (and is not an AMASS
// file, whose names are poses and trans).
bool is_result_layout(const io::NpzFile& npz) noexcept;
// Reads a result file back (at kNetworkFps, the rate results are written at): pose [T,24,3,3] and
// tran [T,3] float32 required, confidence [T] and contact [T,2] when present (else 0); every rotation
// within kRotationTolerance and every value finite. The regime of each frame follows from its confidence
// and the default conf_lo/conf_hi. Throws robustcap::Error naming the file, array, frame and joint.
SequenceResult read_result(const io::NpzFile& npz);

}  // namespace robustcap::fusion
