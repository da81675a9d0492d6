#pragma once
// The live engine: packets in, poses out, no sockets (the server and `robustcap replay` both drive
// it, which is what makes a replay bit-exact).
//
// IMU frames drive the estimator: each IMU packet of a subject is one 60-Hz estimator step, using
// the newest keypoints received for that subject (held between camera frames, as the authors did;
// before any arrive the keypoints have confidence 0 and the step is inertial-only). An IMU that is
// absent from a packet keeps its last reading. One Estimator per subject, all on one shared
// MethodWeights; every subject's state is built at construction, so handling a packet never
// allocates (the JSON encoding's parser excepted) and never throws.
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "robustcap/base/status.h"
#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/live/calibration.h"
#include "robustcap/live/packets.h"
#include "robustcap/math/filled.h"

namespace robustcap::live {

struct EngineOptions {
  int max_subjects = 4;  // subject ids 0 .. max_subjects-1 (an estimator each, built up front)
  // Estimator settings; the authors' live demo used the live values (spec §5.3).
  fusion::EstimatorOptions estimator = fusion::EstimatorOptions::live_values();
  // Throws robustcap::Error(kValue) for max_subjects outside 1..64 and invalid estimator options.
  void validate() const;
};

// One output frame.
struct PoseFrame {
  std::uint16_t subject = 0;
  std::uint32_t sequence = 0;   // sequence number of the IMU packet that produced it
  std::int64_t t_ns = 0;        // its timestamp
  std::uint64_t frame = 0;      // the subject's frame counter (0 = first frame)
  std::array<Mat3f, body::kNumJoints> local_rotations = math::identity_matrices<body::kNumJoints>();  // joint 0: camera_R_root
  Vec3f p_camera_root = Vec3f::Zero();                     // metres
  float confidence = 0;                                    // mean landmark confidence
  std::array<float, 2> contact{};                          // left, right foot
  Mat3f camera_R_model = Mat3f::Identity();                // the subject's camera extrinsic (Eq. 6)
};
// Fixed binary form of a PoseFrame (little-endian; recording and bit-exact comparisons): u16
// subject, u32 sequence, i64 t_ns, u64 frame, 216 f32 rotations, 3 f32 root, f32 confidence,
// 2 f32 contact, 9 f32 camera_R_model.
inline constexpr std::size_t kPoseFrameBytes = 2 + 4 + 8 + 8 + (216 + 3 + 1 + 2 + 9) * 4;
void serialize_pose_frame(const PoseFrame& frame, std::span<std::uint8_t, kPoseFrameBytes> out) noexcept;
void deserialize_pose_frame(std::span<const std::uint8_t, kPoseFrameBytes> in, PoseFrame& frame) noexcept;

// What handle() did with a packet.
enum class HandleResult : std::uint8_t {
  kPose,       // an estimator step ran: `out` holds the pose
  kAbsorbed,   // accepted, no pose (keypoints held, session set, the authors' first datagram)
};

class LiveEngine {
 public:
  // `weights` and `body` must outlive the engine. Without a calibration, inertial IMU packets are
  // refused and gravity comes from session packets (default: the estimator options' gravity).
  LiveEngine(const fusion::MethodWeights& weights, const body::BodyModel& body,
             std::optional<Calibration> calibration, EngineOptions options = {});
  ~LiveEngine();
  LiveEngine(LiveEngine&&) noexcept;
  LiveEngine& operator=(LiveEngine&&) noexcept;

  // One parsed packet. Failures (unknown subject, no calibration for inertial data, an IMU never
  // seen, an estimator rejection) leave every state untouched. Never throws.
  Status handle(const Packet& packet, PoseFrame& out, HandleResult& result) noexcept;

  const EngineOptions& options() const noexcept { return options_; }
  const std::optional<Calibration>& calibration() const noexcept { return calibration_; }
  // Frames produced for a subject so far.
  std::uint64_t frames(int subject) const noexcept;
  // What a subject's last estimator step ran on (the camera-frame IMUs, absent ones held, and the
  // keypoints held since the last camera frame): a take's sensor file (take.h) is these frames.
  // Valid for 0..max_subjects-1.
  const fusion::SensorFrame& sensor_frame(int subject) const noexcept;
  // The camera_R_model of the last session packet (or the authors' first datagram) of a subject,
  // none before one arrived: what a take that starts mid-session writes first so it replays alone.
  const std::optional<Mat3f>& session_camera_R_model(int subject) const noexcept;
  // Starts every subject afresh as a new engine would (a new estimator, frame counter 0, no IMU seen,
  // no keypoints), keeping the calibration and what session packets set. A take starts with it, so
  // that its recording replays and exports exactly. Allocates (the estimators), once per take.
  void restart_subjects();
  // A subject's gravity (unit "down", camera frame: the calibration's or the last session packet's),
  // what the live output frame (output_frame.h) aligns poses with. (0, 1, 0) outside 0..max_subjects-1.
  Vec3f camera_gravity(int subject) const noexcept;

 private:
  struct Subject;  // holds its estimator, which holds the weights and the body
  const fusion::MethodWeights* weights_;
  const body::BodyModel* body_;
  std::optional<Calibration> calibration_;
  EngineOptions options_;
  std::vector<std::unique_ptr<Subject>> subjects_;
  bool authors_first_seen_ = false;
};

}  // namespace robustcap::live
