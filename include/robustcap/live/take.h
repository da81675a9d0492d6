#pragma once
// A recorded take (recording.h: `serve --record-dir` or `--record`) as what other tools read, per
// subject: the sensor frames its estimator ran on (the sensor-file contract: `run`, `eval` and the
// refinement take them) and the poses the server sent (the result-file contract), both at 60 Hz
// from the subject's first pose; and a summary for `robustcap take list` that needs no weights.
//
// The sensor frames come from replaying the recording's inputs through a fresh LiveEngine
// (recording.h replay), so they are exactly what the live estimator saw: camera-frame IMUs after
// the calibration, absent IMUs held, keypoints held between camera frames. `run --live` (or without
// --live for a take recorded with the paper's options) on them gives the live poses bit for bit.
// A recording cut short (a killed server) gives everything up to its last complete record.
//
// Whole-take, offline code: it allocates and throws robustcap::Error.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/live/recording.h"

namespace robustcap::live {

struct TakeSubject {
  int subject = 0;
  fusion::SensorRecording sensors;  // what its estimator ran on, frame by frame (gravity: the first frame's)
  fusion::SequenceResult live;      // the poses the server sent for it (the recorded outputs)
  std::vector<std::int64_t> t_ns;   // each frame's reading timestamp (the sender's clock)
  bool gravity_changed = false;     // a session packet changed the gravity mid-take (the file has the first)
  // The intrinsics and image size its keypoints came with, when the sender sent them image-normalised
  // (the capture page does); the last ones of the take.
  bool has_camera_K = false;
  Mat3f camera_K = Mat3f::Identity();
  std::array<float, 2> image_size_px{};
};

struct Take {
  RecordingHeader header;
  std::vector<TakeSubject> subjects;  // by subject id, those that produced at least one pose
  ReplayReport replay;                // the replay's check against the recorded poses
  bool truncated = false;             // the file ends in a partial record (a killed server)
};

// Replays `recording` with `weights` and `body` (those the server ran) and collects every subject's
// sensor frames and recorded poses. Throws robustcap::Error(kValue) when the replay's poses differ
// from the recorded ones (other weights than the take's, naming both).
Take read_take(const Recording& recording, const fusion::MethodWeights& weights, const body::BodyModel& body);

// One pose frame appended to a result (its regime from `thresholds`, the estimator options the
// poses were made with): how the live poses become result files.
void append_pose(const PoseFrame& frame, fusion::SequenceResult& result, const fusion::EstimatorOptions& thresholds);

// Frames [first, end) of a subject (clamped to what it has): sensors, poses and timestamps. A cut
// that does not start at frame 0 starts a new sequence for `run` (first_frame), so `run` on it
// restarts the estimator there instead of continuing the live state.
TakeSubject cut_take(const TakeSubject& subject, int first, int end);

// What `take list` shows, from the file alone (no replay, no weights).
struct TakeSummary {
  std::string name;            // the header's, else the file's stem
  std::string started_utc;     // empty for recordings without it
  std::vector<int> subjects;   // ids with poses
  double duration_s = 0;       // the longest subject's poses at 60 Hz
  std::uint64_t poses = 0;
  std::uint64_t imu_packets = 0, keypoint_packets = 0, session_packets = 0, authors_packets = 0;
  bool inertial = false;       // raw inertial IMU packets (a calibrated rig) were seen
  bool camera_frame_imus = false;  // camera-frame IMU packets (the simulated rig, bridges)
  bool vision = false;         // some keypoints had a confidence above 0
  bool calibrated = false;     // the header carries a calibration
  std::string weights;
  bool truncated = false;
};
// Throws robustcap::Error like read_recording for a file that is not a recording. `name` is used
// when the header has none.
TakeSummary summarize_take(const std::filesystem::path& path);
TakeSummary summarize_take(const Recording& recording, const std::string& name);

}  // namespace robustcap::live
