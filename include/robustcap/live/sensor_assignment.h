#pragma once
// Guided sensor assignment: "move the sensor on your left forearm now". For `window_s` seconds the
// flow watches how far every sensor of the hub turns (SensorHub::turned_deg); the one that turned
// most, by at least `min_turn_deg` and `margin` times the next one, is put on the site. The server
// runs it (POST /sensors {"site": "left_forearm"}, GET /sensors; server.h), the viewer has a panel
// for it, and the result is what a sensors file (sensor_hub.h) saves. Assign before calibrating:
// the calibration is per site, so a site that changes sensor needs a new one.
//
// Not the per-reading path: start() allocates (a snapshot per sensor). Not thread-safe (the server
// holds the hub's mutex).
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "robustcap/live/sensor_hub.h"

namespace robustcap::live {

struct SensorAssignmentOptions {
  double window_s = 3.0;      // how long the user moves the sensor, seconds
  // The least turn that counts as "moved", degrees: a worn sensor of a person standing still turns
  // a few degrees in 3 s; waving a forearm turns it by hundreds.
  double min_turn_deg = 45.0;
  double margin = 2.0;        // the moved sensor must have turned this many times the next one
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

enum class AssignmentPhase : std::uint8_t { kIdle, kMoving, kDone, kFailed };
std::string_view to_string(AssignmentPhase phase) noexcept;  // "idle", "moving", "done", "failed"

class SensorAssignmentFlow {
 public:
  explicit SensorAssignmentFlow(SensorAssignmentOptions options = {});
  // Starts the window for site `imu` (IMU order) at now_ns. Throws robustcap::Error(kValue) for a
  // site outside 0..5.
  void start(const SensorHub& hub, int imu, std::int64_t now_ns);
  // Ends the window once it has passed: assigns the moved sensor in `hub` (kDone) or says why not
  // (kFailed). Returns true when this call ended it.
  bool advance(SensorHub& hub, std::int64_t now_ns);
  AssignmentPhase phase() const noexcept { return phase_; }
  const std::string& message() const noexcept { return message_; }
  // {"phase", "site", "prompt", "remaining_s", "sensor" (the id assigned), "message",
  //  "turned_deg": {id: degrees, ...} (while moving and after)}.
  nlohmann::json state_json(const SensorHub& hub, std::int64_t now_ns) const;

 private:
  SensorAssignmentOptions options_;
  AssignmentPhase phase_ = AssignmentPhase::kIdle;
  int imu_ = -1;
  std::int64_t ends_ns_ = 0;
  std::vector<double> turned_at_start_;  // per hub sensor
  std::vector<double> turned_;           // per hub sensor, over the window (when it ended)
  std::string sensor_, message_;
};

}  // namespace robustcap::live
