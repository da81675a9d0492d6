#include "robustcap/live/calibration_flow.h"

#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
#include "robustcap/fusion/sensor_frame.h"

namespace robustcap::live {
namespace {

constexpr double kNsPerSecond = 1e9;

std::int64_t to_ns(double seconds) { return static_cast<std::int64_t>(std::llround(seconds * kNsPerSecond)); }

}  // namespace

std::string_view to_string(CalibrationStep step) noexcept {
  switch (step) {
    case CalibrationStep::kModelAxes: return "model-axes";
    case CalibrationStep::kCameraAxes: return "camera-axes";
    case CalibrationStep::kBodyPose: return "body-pose";
  }
  return "?";
}

std::string_view to_string(FlowPhase phase) noexcept {
  switch (phase) {
    case FlowPhase::kIdle: return "idle";
    case FlowPhase::kCountdown: return "countdown";
    case FlowPhase::kHolding: return "holding";
    case FlowPhase::kDone: return "done";
    case FlowPhase::kFailed: return "failed";
  }
  return "?";
}

void CalibrationFlowOptions::validate() const {
  const auto positive = [](double v, const char* name, double upper) {
    if (!std::isfinite(v) || !(v > 0) || v > upper)
      throw Error(ErrorKind::kValue, std::string("CalibrationFlowOptions.") + name + ": expected > 0 and <= " +
                                         std::to_string(static_cast<int>(upper)) + ", got " + std::to_string(v));
  };
  if (!std::isfinite(countdown_s) || countdown_s < 0 || countdown_s > 60)
    throw Error(ErrorKind::kValue, "CalibrationFlowOptions.countdown_s: expected 0..60, got " + std::to_string(countdown_s));
  positive(hold_s, "hold_s", 60);
  positive(imu_rate_hz, "imu_rate_hz", 1000);
  if (!std::isfinite(min_fraction) || !(min_fraction > 0) || min_fraction > 1)
    throw Error(ErrorKind::kValue, "CalibrationFlowOptions.min_fraction: expected in (0, 1], got " + std::to_string(min_fraction));
  if (tries < 1 || tries > 100)
    throw Error(ErrorKind::kValue, "CalibrationFlowOptions.tries: expected 1..100, got " + std::to_string(tries));
  calibration_options().validate();
}

CalibrationOptions CalibrationFlowOptions::calibration_options() const {
  CalibrationOptions o = calibration;
  o.samples = std::max(1, static_cast<int>(std::ceil(hold_s * imu_rate_hz - 1e-9)));
  o.min_samples = std::clamp(static_cast<int>(std::ceil(min_fraction * o.samples - 1e-9)), 1, o.samples);
  return o;
}

CalibrationFlow::CalibrationFlow(CalibrationFlowOptions options, const Mat3f& model_R_inertial,
                                 const Mat3f& camera_R_inertial)
    : options_(std::move(options)), model_R_inertial_(model_R_inertial), camera_R_inertial_(camera_R_inertial) {
  options_.validate();
  calibration_options_ = options_.calibration_options();
  if (options_.skip_frame_poses &&
      (!math::is_rotation(model_R_inertial_, fusion::kRotationTolerance) ||
       !math::is_rotation(camera_R_inertial_, fusion::kRotationTolerance)))
    throw Error(ErrorKind::kValue, "calibration flow: skip_frame_poses: expected rotation matrices for the kept frames");
  // Late or duplicated packets can exceed the nominal count; twice it leaves room without reallocating.
  hold_.reserve(static_cast<std::size_t>(calibration_options_.samples) * 2);
}

void CalibrationFlow::start(std::int64_t now_ns) {
  step_ = options_.skip_frame_poses ? CalibrationStep::kBodyPose : CalibrationStep::kModelAxes;
  attempt_ = 1;
  message_.clear();
  summary_ = {};
  result_.reset();
  begin_countdown(now_ns);
  pending_ = Pending::kStarted;
}

void CalibrationFlow::begin_countdown(std::int64_t now_ns) {
  phase_ = FlowPhase::kCountdown;
  phase_end_ns_ = now_ns + to_ns(options_.countdown_s);
  last_tick_ = -1;
}

FlowEvent CalibrationFlow::advance(std::int64_t now_ns) {
  // Transitions happen at their scheduled time, not when advance() notices them, so a caller that
  // polls late (the server advances on packets and GETs) keeps every countdown and hold on schedule.
  const std::int64_t due_ns = phase_end_ns_;
  if (pending_ == Pending::kStarted) {
    pending_ = Pending::kNone;
    return FlowEvent::kStepStarted;
  }
  if (pending_ == Pending::kNext) {
    pending_ = Pending::kNone;
    if (step_ == CalibrationStep::kBodyPose) {
      phase_ = FlowPhase::kDone;
      return FlowEvent::kFinished;
    }
    step_ = static_cast<CalibrationStep>(static_cast<int>(step_) + 1);
    attempt_ = 1;
    begin_countdown(due_ns);
    return FlowEvent::kStepStarted;
  }
  if (phase_ == FlowPhase::kCountdown) {
    if (now_ns >= phase_end_ns_) {
      phase_ = FlowPhase::kHolding;
      phase_end_ns_ = due_ns + to_ns(options_.hold_s);
      hold_.clear();
      return FlowEvent::kHoldStarted;
    }
    const int tick = countdown_left_s(now_ns);
    if (tick != last_tick_) {
      last_tick_ = tick;
      return FlowEvent::kCountdownTick;
    }
    return FlowEvent::kNone;
  }
  if (phase_ == FlowPhase::kHolding && now_ns >= phase_end_ns_) {
    if (finish_hold()) {
      pending_ = Pending::kNext;
      return FlowEvent::kStepSucceeded;
    }
    if (attempt_ < options_.tries) {
      ++attempt_;
      begin_countdown(due_ns);
      return FlowEvent::kStepRetry;
    }
    phase_ = FlowPhase::kFailed;
    return FlowEvent::kGaveUp;
  }
  return FlowEvent::kNone;
}

void CalibrationFlow::feed(const RawImuFrame& frame) noexcept {
  if (phase_ != FlowPhase::kHolding || pending_ != Pending::kNone || hold_.size() == hold_.capacity()) return;
  hold_.push_back(frame);
}

bool CalibrationFlow::finish_hold() {
  message_.clear();
  summary_ = {};
  summary_.step = step_;
  summary_.readings = static_cast<int>(hold_.size());
  const std::span<const RawImuFrame> frames(hold_);
  for (int i = 0; i < body::kNumImus; ++i) summary_.imus[i] = summarize_hold(frames, i);
  try {
    switch (step_) {
      case CalibrationStep::kModelAxes: model_R_inertial_ = calibrate_model_frame(frames, calibration_options_); break;
      case CalibrationStep::kCameraAxes: camera_R_inertial_ = calibrate_camera_frame(frames, calibration_options_); break;
      case CalibrationStep::kBodyPose:
        result_ = calibrate_bones(model_R_inertial_, camera_R_inertial_, frames, calibration_options_);
        break;
    }
  } catch (const Error& e) {
    message_ = e.what();
    return false;
  }
  summary_.ok = true;
  return true;
}

int CalibrationFlow::step_number() const noexcept {
  return options_.skip_frame_poses ? 1 : static_cast<int>(step_) + 1;
}

int CalibrationFlow::step_count() const noexcept { return options_.skip_frame_poses ? 1 : kNumCalibrationSteps; }

std::string CalibrationFlow::prompt() const {
  const int ref = calibration_options_.reference_imu;
  const std::string imu = "IMU " + std::to_string(ref) + " (" + std::string(body::imu_name(ref)) + ")";
  switch (step_) {
    case CalibrationStep::kModelAxes:
      return "hold " + imu + " level in front of you with x forward, y left, z up (the body model's axes)";
    case CalibrationStep::kCameraAxes:
      return "camera pose: hold " + imu + " with x up, y right, z forward (along the camera's view)";
    case CalibrationStep::kBodyPose:
      return calibration_options_.pose == HoldPose::kTPose
                 ? "wear all six IMUs and stand in T-pose (arms straight out to the sides, facing the camera)"
                 : "wear all six IMUs and stand in N-pose (arms straight down at the sides, facing the camera)";
  }
  return {};
}

double CalibrationFlow::seconds_left(std::int64_t now_ns) const noexcept {
  if (phase_ != FlowPhase::kCountdown && phase_ != FlowPhase::kHolding) return 0;
  return std::max(0.0, static_cast<double>(phase_end_ns_ - now_ns) / kNsPerSecond);
}

int CalibrationFlow::countdown_left_s(std::int64_t now_ns) const noexcept {
  return static_cast<int>(std::ceil(seconds_left(now_ns) - 1e-9));
}

nlohmann::json CalibrationFlow::state_json(std::int64_t now_ns) const {
  nlohmann::json imus = nlohmann::json::array();
  for (int i = 0; i < body::kNumImus; ++i) {
    const HoldStats& s = summary_.imus[i];
    imus.push_back({{"name", std::string(body::imu_name(i))},
                    {"samples", s.samples},
                    {"spread_deg", s.angular_spread_deg},
                    {"residual_deg", s.angular_rms_deg}});
  }
  nlohmann::json j = {{"phase", std::string(to_string(phase_))},
                      {"step", std::string(to_string(step_))},
                      {"step_number", step_number()},
                      {"step_count", step_count()},
                      {"attempt", attempt_},
                      {"tries", options_.tries},
                      {"prompt", phase_ == FlowPhase::kIdle ? std::string() : prompt()},
                      {"seconds_left", seconds_left(now_ns)},
                      {"message", message_},
                      {"pose", std::string(to_string(calibration_options_.pose))},
                      {"max_spread_deg", calibration_options_.stillness.max_angular_spread_deg},
                      {"last_hold", {{"step", std::string(to_string(summary_.step))}, {"ok", summary_.ok},
                                     {"readings", summary_.readings}, {"imus", imus}}}};
  if (result_ && phase_ == FlowPhase::kDone) j["residual_deg"] = result_->residual_deg;
  return j;
}

}  // namespace robustcap::live
