#include "robustcap/fusion/estimator_options.h"

#include <cmath>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::fusion {
namespace {

[[noreturn]] void bad(const std::string& field, const std::string& expected, double got) {
  throw Error(ErrorKind::kUsage,
              "estimator options: " + field + ": expected " + expected + ", got " + std::to_string(got));
}

}  // namespace

void EstimatorOptions::validate() const {
  if (!std::isfinite(conf_lo) || conf_lo < 0 || conf_lo >= 1) bad("conf_lo", "a value in [0,1)", conf_lo);
  if (!std::isfinite(conf_hi) || conf_hi <= conf_lo || conf_hi > 1)
    bad("conf_hi", "a value in (conf_lo=" + std::to_string(conf_lo) + ",1]", conf_hi);
  if (!std::isfinite(contact_threshold) || contact_threshold <= 0 || contact_threshold >= 1)
    bad("contact_threshold", "a probability in (0,1)", contact_threshold);
  if (!std::isfinite(reprojection_smooth) || reprojection_smooth <= 0)
    bad("reprojection_smooth", "a positive value", reprojection_smooth);
  if (live_update_frequency < 0) bad("live_update_frequency", "a frame count >= 0", live_update_frequency);
  if (!std::isfinite(translation_filter) || translation_filter < 0)
    bad("translation_filter", "a weight >= 0", translation_filter);
  if (!std::isfinite(distance_threshold_m) || distance_threshold_m <= 0)
    bad("distance_threshold_m", "a distance > 0", distance_threshold_m);
  if (!std::isfinite(height_tolerance_m) || height_tolerance_m < 0)
    bad("height_tolerance_m", "a distance >= 0", height_tolerance_m);
  const float norm = camera_gravity.norm();
  if (!camera_gravity.allFinite() || std::abs(norm - 1.0f) > 0.01f)
    bad("camera_gravity", "a unit vector (norm within 0.01 of 1)", norm);
}

EstimatorOptions EstimatorOptions::live_values() {
  EstimatorOptions o;
  o.conf_lo = 0.85;
  o.conf_hi = 0.9;
  o.translation_filter = 0.01;
  o.live = true;
  return o;
}

}  // namespace robustcap::fusion
