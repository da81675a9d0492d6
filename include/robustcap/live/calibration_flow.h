#pragma once
// The guided calibration of spec §10.4 as a clock-driven state machine, shared by
// `robustcap calibrate` (terminal prompts) and `robustcap serve` (/calibration, the viewer's panel).
//
// Steps, in order (calibration.h for the maths):
//   kModelAxes:  hold the reference IMU with x forward, y left, z up   -> model_R_inertial
//   kCameraAxes: hold it with x up, y right, z forward (camera axes)    -> camera_R_inertial
//   kBodyPose:   wear every IMU and stand in the T-pose / N-pose        -> sensor_R_bone per IMU
// Each step: a prompt, a countdown of `countdown_s` (the person gets into position; nothing needs
// a key press, so the flow is scriptable and testable), a hold of `hold_s` whose readings are
// collected, then the result. A failed hold (an IMU moved, is missing, too few readings) is retried
// after a new countdown, up to `tries` times per step; then the flow gives up.
//
// Time is passed in by the caller (steady-clock nanoseconds) so tests and the server drive it
// without sleeping. Readings arriving outside a hold are ignored. The hold buffer is reserved up
// front: feeding a reading never allocates; finishing a hold (the calibration maths, the message)
// does, once per step.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "robustcap/live/calibration.h"

namespace robustcap::live {

enum class CalibrationStep : std::uint8_t { kModelAxes, kCameraAxes, kBodyPose };
inline constexpr int kNumCalibrationSteps = 3;
std::string_view to_string(CalibrationStep step) noexcept;  // "model-axes", "camera-axes", "body-pose"

enum class FlowPhase : std::uint8_t {
  kIdle,       // not started
  kCountdown,  // prompt shown, counting down to the hold
  kHolding,    // collecting readings: hold still
  kDone,       // every step succeeded: result() holds the calibration
  kFailed,     // a step failed `tries` times: message() says why
};
std::string_view to_string(FlowPhase phase) noexcept;  // "idle", "countdown", "holding", "done", "failed"

// What one advance() call did (at most one transition per call: loop until kNone).
enum class FlowEvent : std::uint8_t {
  kNone,
  kStepStarted,     // a step's first countdown began (prompt() is the new instruction)
  kCountdownTick,   // the whole seconds left of the countdown changed (countdown_left_s())
  kHoldStarted,     // the hold began: "hold still"
  kStepSucceeded,   // the hold passed (step_summary() has the numbers)
  kStepRetry,       // the hold failed (message()); a new countdown of the same step began
  kFinished,        // the last step passed: phase kDone
  kGaveUp,          // the hold failed for the last allowed time: phase kFailed
};

struct CalibrationFlowOptions {
  // Reference IMU, hold pose, stillness limits, acceleration offset. `samples` and `min_samples`
  // are derived from hold_s and imu_rate_hz (calibration_options()), whatever is set here.
  CalibrationOptions calibration;
  double countdown_s = 3.0;   // seconds between a prompt and its hold (getting into position)
  double hold_s = 2.0;        // seconds of readings per hold (2 s at 60 Hz = the authors' 120)
  double imu_rate_hz = 60.0;  // the rig's rate: a hold expects hold_s * rate readings
  // Fraction of the expected readings each IMU must deliver; fewer means it is missing or lossy.
  double min_fraction = 0.5;
  int tries = 3;              // holds per step before giving up
  // Skip steps 1 and 2 and keep model_R_inertial / camera_R_inertial given to the constructor (the
  // IMUs' inertial frame is unchanged since an earlier calibration; only the mounting changed).
  bool skip_frame_poses = false;
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
  // `calibration` with samples = ceil(hold_s * imu_rate_hz), min_samples = ceil(min_fraction * samples).
  CalibrationOptions calibration_options() const;
};

// The numbers of the last finished hold, for the prompt lines and the viewer.
struct StepSummary {
  CalibrationStep step = CalibrationStep::kModelAxes;
  bool ok = false;
  int readings = 0;                                  // frames collected in the hold
  std::array<HoldStats, body::kNumImus> imus{};      // per IMU (only the reference IMU for steps 1-2)
};

class CalibrationFlow {
 public:
  // `model_R_inertial` / `camera_R_inertial` are used only with options.skip_frame_poses. Throws
  // robustcap::Error for invalid options.
  explicit CalibrationFlow(CalibrationFlowOptions options, const Mat3f& model_R_inertial = Mat3f::Identity(),
                           const Mat3f& camera_R_inertial = Mat3f::Identity());

  // Starts (or restarts) from the first step; the first countdown begins at now_ns.
  void start(std::int64_t now_ns);
  // One transition due at now_ns, or kNone.
  FlowEvent advance(std::int64_t now_ns);
  // A reading; kept only while holding (and up to the reserved capacity). Never allocates.
  void feed(const RawImuFrame& frame) noexcept;

  FlowPhase phase() const noexcept { return phase_; }
  CalibrationStep step() const noexcept { return step_; }
  int step_number() const noexcept;           // 1-based among the steps this flow runs
  int step_count() const noexcept;            // 3, or 1 with skip_frame_poses
  int attempt() const noexcept { return attempt_; }  // 1-based try of the current step
  const CalibrationFlowOptions& options() const noexcept { return options_; }
  // The instruction of the current step ("hold IMU 0 (left_forearm) with x forward, y left, z up").
  std::string prompt() const;
  // Whole seconds left (rounded up) of the countdown, or of the hold while holding.
  int countdown_left_s(std::int64_t now_ns) const noexcept;
  double seconds_left(std::int64_t now_ns) const noexcept;  // of the current countdown or hold
  // Why the last hold failed (empty when it passed).
  const std::string& message() const noexcept { return message_; }
  const StepSummary& step_summary() const noexcept { return summary_; }
  // The calibration, once phase() == kDone.
  const std::optional<Calibration>& result() const noexcept { return result_; }

  // {"phase","step","step_number","step_count","attempt","tries","prompt","seconds_left",
  //  "message","pose","imus":[{"name","samples","spread_deg","residual_deg"} x6 of the last hold],
  //  "residual_deg":[6] once done}
  nlohmann::json state_json(std::int64_t now_ns) const;

 private:
  void begin_countdown(std::int64_t now_ns);
  bool finish_hold();  // true: the step passed

  CalibrationFlowOptions options_;
  CalibrationOptions calibration_options_;
  Mat3f model_R_inertial_, camera_R_inertial_;
  FlowPhase phase_ = FlowPhase::kIdle;
  CalibrationStep step_ = CalibrationStep::kModelAxes;
  int attempt_ = 1;
  std::int64_t phase_end_ns_ = 0;
  int last_tick_ = -1;
  enum class Pending : std::uint8_t { kNone, kStarted, kNext } pending_ = Pending::kNone;
  std::vector<RawImuFrame> hold_;
  std::string message_;
  StepSummary summary_;
  std::optional<Calibration> result_;
};

}  // namespace robustcap::live
