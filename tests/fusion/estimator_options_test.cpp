#include <gtest/gtest.h>

#include <functional>
#include <limits>

#include "robustcap/base/error.h"
#include "robustcap/fusion/estimator_options.h"

namespace robustcap::fusion {
namespace {

TEST(EstimatorOptions, DefaultsAreTheAuthorsEvaluationSettings) {
  const EstimatorOptions o;
  EXPECT_NO_THROW(o.validate());
  EXPECT_EQ(o.conf_lo, 0.7);
  EXPECT_EQ(o.conf_hi, 0.8);
  EXPECT_EQ(o.contact_threshold, 0.7);
  EXPECT_TRUE(o.use_flat_floor);
  EXPECT_FALSE(o.use_reprojection);
  EXPECT_EQ(o.reprojection_smooth, 1.0);
  EXPECT_TRUE(o.use_vision_updater);
  EXPECT_TRUE(o.use_imu_updater);
  EXPECT_FALSE(o.live);
  EXPECT_EQ(o.live_update_frequency, 30);
  EXPECT_EQ(o.translation_filter, 0.05);
  EXPECT_EQ(o.distance_threshold_m, 10.0);
  EXPECT_EQ(o.height_tolerance_m, 0.15);
  EXPECT_EQ(o.camera_gravity, math::Vec3f(-0.0029f, 0.9980f, -0.0273f));
}

TEST(EstimatorOptions, LiveValues) {
  const EstimatorOptions o = EstimatorOptions::live_values();
  EXPECT_NO_THROW(o.validate());
  EXPECT_EQ(o.conf_lo, 0.85);
  EXPECT_EQ(o.conf_hi, 0.9);
  EXPECT_EQ(o.translation_filter, 0.01);
  EXPECT_TRUE(o.live);
  EXPECT_EQ(o.live_update_frequency, 30);
}

void expect_rejected(const std::function<void(EstimatorOptions&)>& change, const std::string& field) {
  EstimatorOptions o;
  change(o);
  try {
    o.validate();
    ADD_FAILURE() << field << " accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kUsage);
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(EstimatorOptions, ValidateNamesTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  expect_rejected([](auto& o) { o.conf_lo = -0.1; }, "conf_lo");
  expect_rejected([&](auto& o) { o.conf_lo = nan; }, "conf_lo");
  expect_rejected([](auto& o) { o.conf_hi = 0.7; }, "conf_hi");  // not above conf_lo
  expect_rejected([](auto& o) { o.conf_hi = 1.5; }, "conf_hi");
  expect_rejected([](auto& o) { o.contact_threshold = 1.0; }, "contact_threshold");
  expect_rejected([](auto& o) { o.reprojection_smooth = 0; }, "reprojection_smooth");
  expect_rejected([](auto& o) { o.live_update_frequency = -1; }, "live_update_frequency");
  expect_rejected([](auto& o) { o.translation_filter = -0.01; }, "translation_filter");
  expect_rejected([](auto& o) { o.distance_threshold_m = 0; }, "distance_threshold_m");
  expect_rejected([](auto& o) { o.height_tolerance_m = -1; }, "height_tolerance_m");
  expect_rejected([](auto& o) { o.camera_gravity = math::Vec3f(0, 2, 0); }, "camera_gravity");
  expect_rejected([](auto& o) { o.camera_gravity = math::Vec3f(0, std::nanf(""), 0); }, "camera_gravity");
}

}  // namespace
}  // namespace robustcap::fusion
