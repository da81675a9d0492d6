#include "robustcap/live/sensor_assignment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"

namespace robustcap::live {

void SensorAssignmentOptions::validate() const {
  for (const auto& [name, v] : {std::pair{"window_s", window_s}, {"min_turn_deg", min_turn_deg}})
    if (!(v > 0) || !std::isfinite(v))
      throw Error(ErrorKind::kValue, std::string("SensorAssignmentOptions.") + name + ": expected a positive number, got " + std::to_string(v));
  if (!(margin >= 1) || !std::isfinite(margin))
    throw Error(ErrorKind::kValue, "SensorAssignmentOptions.margin: expected >= 1, got " + std::to_string(margin));
}

std::string_view to_string(AssignmentPhase phase) noexcept {
  switch (phase) {
    case AssignmentPhase::kIdle: return "idle";
    case AssignmentPhase::kMoving: return "moving";
    case AssignmentPhase::kDone: return "done";
    case AssignmentPhase::kFailed: return "failed";
  }
  return "unknown";
}

SensorAssignmentFlow::SensorAssignmentFlow(SensorAssignmentOptions options) : options_(options) { options_.validate(); }

void SensorAssignmentFlow::start(const SensorHub& hub, int imu, std::int64_t now_ns) {
  if (imu < 0 || imu >= body::kNumImus)
    throw Error(ErrorKind::kValue, "sensor assignment: site " + std::to_string(imu) + ": expected 0..5");
  imu_ = imu;
  phase_ = AssignmentPhase::kMoving;
  ends_ns_ = now_ns + static_cast<std::int64_t>(options_.window_s * 1e9);
  turned_at_start_.assign(static_cast<std::size_t>(hub.sensor_count()), 0.0);
  for (int k = 0; k < hub.sensor_count(); ++k) turned_at_start_[k] = hub.turned_deg(k);
  turned_.clear();
  sensor_.clear();
  message_ = "move the sensor on your " + std::string(body::imu_name(imu)) + " now";
}

bool SensorAssignmentFlow::advance(SensorHub& hub, std::int64_t now_ns) {
  if (phase_ != AssignmentPhase::kMoving || now_ns < ends_ns_) return false;
  turned_.assign(static_cast<std::size_t>(hub.sensor_count()), 0.0);
  for (int k = 0; k < hub.sensor_count(); ++k)
    turned_[k] = hub.turned_deg(k) - (k < static_cast<int>(turned_at_start_.size()) ? turned_at_start_[k] : 0.0);
  int best = -1;
  double first = 0, second = 0;
  for (int k = 0; k < static_cast<int>(turned_.size()); ++k) {
    if (turned_[k] > first) {
      second = first;
      first = turned_[k];
      best = k;
    } else {
      second = std::max(second, turned_[k]);
    }
  }
  const std::string site(body::imu_name(imu_));
  char numbers[96];
  std::snprintf(numbers, sizeof numbers, "%.0f degrees, the next %.0f", first, second);
  if (best < 0 || first < options_.min_turn_deg) {
    phase_ = AssignmentPhase::kFailed;
    message_ = site + ": no sensor turned by " + std::to_string(static_cast<int>(options_.min_turn_deg)) +
               " degrees or more (the most: " + std::to_string(static_cast<int>(first)) + "); move it more, or check it is on";
  } else if (first < options_.margin * second) {
    phase_ = AssignmentPhase::kFailed;
    message_ = site + ": two sensors moved (" + numbers + "); move only the one on your " + site;
  } else {
    const std::vector<SensorHealth> health = hub.health(now_ns);
    hub.assign(best, imu_);
    sensor_ = health[best].id;
    phase_ = AssignmentPhase::kDone;
    message_ = site + ": " + sensor_ + " (" + numbers + ")";
  }
  return true;
}

nlohmann::json SensorAssignmentFlow::state_json(const SensorHub& hub, std::int64_t now_ns) const {
  nlohmann::json j = {{"phase", to_string(phase_)}};
  if (phase_ == AssignmentPhase::kIdle) return j;
  j["site"] = body::imu_name(imu_);
  j["message"] = message_;
  if (phase_ == AssignmentPhase::kMoving) {
    j["prompt"] = message_;
    j["remaining_s"] = std::max(0.0, static_cast<double>(ends_ns_ - now_ns) * 1e-9);
  }
  if (!sensor_.empty()) j["sensor"] = sensor_;
  nlohmann::json turned = nlohmann::json::object();
  const std::vector<SensorHealth> health = hub.health(now_ns);
  for (int k = 0; k < static_cast<int>(health.size()); ++k) {
    const double start = k < static_cast<int>(turned_at_start_.size()) ? turned_at_start_[k] : 0.0;
    turned[health[k].id] = phase_ == AssignmentPhase::kMoving ? hub.turned_deg(k) - start
                                                              : (k < static_cast<int>(turned_.size()) ? turned_[k] : 0.0);
  }
  j["turned_deg"] = turned;
  return j;
}

}  // namespace robustcap::live
