// The guided calibration state machine (calibration_flow.h) on a synthetic clock: the event order of
// a clean run, readings outside holds ignored, a failed hold retried then given up, options checked.
#include "robustcap/live/calibration_flow.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include <nlohmann/json.hpp>

#include "live/synthetic_imu_rig.h"
#include "robustcap/base/error.h"

namespace robustcap::live {
namespace {

using ::testing::HasSubstr;
using testing::angle_deg;
using testing::Rig;

constexpr std::int64_t kFrameNs = 16'666'667;  // 60 Hz

CalibrationFlowOptions short_options() {
  CalibrationFlowOptions o;
  o.countdown_s = 1.0;
  o.hold_s = 1.0;
  o.tries = 2;
  return o;
}

// Runs `flow` frame by frame at 60 Hz; before each frame every due event is recorded, then the
// frame the person holds for the current step is fed.
struct Driver {
  CalibrationFlow& flow;
  const Rig& rig;
  std::mt19937_64 rng{3};
  std::int64_t now = 0;
  std::vector<FlowEvent> events;
  int moving_imu = -1;
  int frame = 0;

  RawImuFrame reading() {
    switch (flow.step()) {
      case CalibrationStep::kModelAxes: return rig.reference_frame(0, model_R_sensor_axes_aligned(), rng, 0.3f);
      case CalibrationStep::kCameraAxes:
        return rig.reference_frame(0, Mat3f(rig.camera_R_model().transpose() * sensor_R_camera_axes_aligned().transpose()),
                                   rng, 0.3f);
      case CalibrationStep::kBodyPose: break;
    }
    auto bones = hold_pose_bone_orientations(flow.options().calibration.pose);
    if (moving_imu >= 0) bones[moving_imu] = bones[moving_imu] * math::rotation_y(0.01f * static_cast<float>(frame));
    return rig.frame(bones, rng, 0.3f, 0.02f);
  }
  void run(int max_frames) {
    flow.start(now);
    for (; frame < max_frames; ++frame, now += kFrameNs) {
      for (FlowEvent e = flow.advance(now); e != FlowEvent::kNone; e = flow.advance(now)) events.push_back(e);
      if (flow.phase() == FlowPhase::kDone || flow.phase() == FlowPhase::kFailed) return;
      flow.feed(reading());
    }
  }
};

TEST(CalibrationFlow, CleanRunGoesThroughEveryStepInOrder) {
  std::mt19937_64 rng(1);
  const Rig rig(rng);
  CalibrationFlow flow(short_options());
  EXPECT_EQ(flow.phase(), FlowPhase::kIdle);
  Driver d{flow, rig};
  d.run(60 * 20);
  ASSERT_EQ(flow.phase(), FlowPhase::kDone) << flow.message();
  using E = FlowEvent;
  const std::vector<E> step = {E::kStepStarted, E::kCountdownTick, E::kHoldStarted, E::kStepSucceeded};
  std::vector<E> expected;
  for (int s = 0; s < 3; ++s) expected.insert(expected.end(), step.begin(), step.end());
  expected.push_back(E::kFinished);
  EXPECT_EQ(d.events, expected);
  // Three steps of 1 s countdown + 1 s hold, at 60 Hz: about 360 frames.
  EXPECT_NEAR(d.frame, 360, 4);
  ASSERT_TRUE(flow.result().has_value());
  for (int i = 0; i < body::kNumImus; ++i) EXPECT_LT(angle_deg(flow.result()->sensor_R_bone[i], rig.sensor_R_bone[i]), 1.0);
  EXPECT_NEAR(flow.step_summary().readings, 60, 1);  // the hold collected hold_s * 60 readings
  const nlohmann::json state = flow.state_json(d.now);
  EXPECT_EQ(state["phase"], "done");
  EXPECT_EQ(state["residual_deg"].size(), 6u);
}

TEST(CalibrationFlow, CountdownTicksEverySecondAndReadingsOutsideHoldsAreIgnored) {
  std::mt19937_64 rng(2);
  const Rig rig(rng);
  CalibrationFlowOptions o = short_options();
  o.countdown_s = 3.0;
  CalibrationFlow flow(o);
  flow.start(0);
  EXPECT_EQ(flow.advance(0), FlowEvent::kStepStarted);
  EXPECT_EQ(flow.advance(0), FlowEvent::kCountdownTick);
  EXPECT_EQ(flow.countdown_left_s(0), 3);
  EXPECT_EQ(flow.advance(500'000'000), FlowEvent::kNone);  // still "3"
  // Readings during the countdown do not count towards the hold.
  std::mt19937_64 r(4);
  for (int k = 0; k < 500; ++k) flow.feed(rig.reference_frame(0, model_R_sensor_axes_aligned(), r, 0.3f));
  EXPECT_EQ(flow.advance(1'000'000'001), FlowEvent::kCountdownTick);
  EXPECT_EQ(flow.countdown_left_s(1'000'000'001), 2);
  EXPECT_EQ(flow.advance(3'000'000'000), FlowEvent::kHoldStarted);
  EXPECT_EQ(flow.phase(), FlowPhase::kHolding);
  // An empty hold fails with the count and the expected minimum (60 Hz * 1 s * 0.5).
  EXPECT_EQ(flow.advance(4'000'000'000), FlowEvent::kStepRetry);
  EXPECT_THAT(flow.message(), HasSubstr("model-axes hold: 0 readings, expected at least 30"));
  EXPECT_EQ(flow.attempt(), 2);
  EXPECT_EQ(flow.phase(), FlowPhase::kCountdown);
}

TEST(CalibrationFlow, LatePollingKeepsTheSchedule) {
  // Nobody polls for 10 s: the countdowns and holds still happened on schedule (and held nothing).
  CalibrationFlow flow(short_options());
  flow.start(0);
  std::vector<FlowEvent> events;
  for (FlowEvent e = flow.advance(10'000'000'000); e != FlowEvent::kNone; e = flow.advance(10'000'000'000)) events.push_back(e);
  using E = FlowEvent;
  EXPECT_EQ(events, (std::vector<E>{E::kStepStarted, E::kHoldStarted, E::kStepRetry, E::kHoldStarted, E::kGaveUp}));
  EXPECT_EQ(flow.phase(), FlowPhase::kFailed);
  EXPECT_THAT(flow.message(), HasSubstr("0 readings"));
  // A poll just after the countdown starts a hold that ends 1 s after the countdown did, not after the poll.
  flow.start(0);
  while (flow.advance(1'500'000'000) != FlowEvent::kHoldStarted) {
  }
  EXPECT_NEAR(flow.seconds_left(1'500'000'000), 0.5, 1e-6);
}

TEST(CalibrationFlow, MovingImuIsRetriedThenGivesUp) {
  std::mt19937_64 rng(5);
  const Rig rig(rng);
  CalibrationFlow flow(short_options());
  Driver d{flow, rig};
  d.moving_imu = static_cast<int>(body::Imu::kHead);
  d.run(60 * 20);
  ASSERT_EQ(flow.phase(), FlowPhase::kFailed);
  EXPECT_EQ(flow.step(), CalibrationStep::kBodyPose);
  EXPECT_EQ(flow.attempt(), 2);
  EXPECT_EQ(std::count(d.events.begin(), d.events.end(), FlowEvent::kStepRetry), 1);
  EXPECT_EQ(d.events.back(), FlowEvent::kGaveUp);
  EXPECT_THAT(flow.message(), HasSubstr("IMU 4 (head) moved"));
  EXPECT_FALSE(flow.result().has_value());
  EXPECT_FALSE(flow.step_summary().ok);
  EXPECT_GT(flow.step_summary().imus[4].angular_spread_deg, 3.0);
  const nlohmann::json state = flow.state_json(d.now);
  EXPECT_EQ(state["phase"], "failed");
  EXPECT_THAT(state["message"].get<std::string>(), HasSubstr("head"));
  EXPECT_FALSE(state.contains("residual_deg"));
}

TEST(CalibrationFlow, SkipFramePosesRunsOnlyTheBodyPoseWithTheGivenFrames) {
  std::mt19937_64 rng(6);
  const Rig rig(rng);
  CalibrationFlowOptions o = short_options();
  o.skip_frame_poses = true;
  o.calibration.pose = HoldPose::kNPose;
  CalibrationFlow flow(o, rig.model_R_inertial, rig.camera_R_inertial);
  Driver d{flow, rig};
  d.run(60 * 10);
  ASSERT_EQ(flow.phase(), FlowPhase::kDone) << flow.message();
  EXPECT_EQ(flow.step_count(), 1);
  EXPECT_EQ(std::count(d.events.begin(), d.events.end(), FlowEvent::kStepStarted), 1);
  EXPECT_THAT(flow.prompt(), HasSubstr("N-pose"));
  for (int i = 0; i < body::kNumImus; ++i) EXPECT_LT(angle_deg(flow.result()->sensor_R_bone[i], rig.sensor_R_bone[i]), 1.0);
  EXPECT_THROW(CalibrationFlow(o, Mat3f::Zero(), Mat3f::Identity()), Error);
}

TEST(CalibrationFlow, OptionsValidate) {
  const auto rejects = [](const std::function<void(CalibrationFlowOptions&)>& edit, const std::string& field) {
    CalibrationFlowOptions o;
    edit(o);
    try {
      o.validate();
      ADD_FAILURE() << field;
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), HasSubstr(field));
    }
  };
  EXPECT_NO_THROW(CalibrationFlowOptions{}.validate());
  rejects([](auto& o) { o.countdown_s = -1; }, "countdown_s");
  rejects([](auto& o) { o.hold_s = 0; }, "hold_s");
  rejects([](auto& o) { o.hold_s = std::nan(""); }, "hold_s");
  rejects([](auto& o) { o.imu_rate_hz = 0; }, "imu_rate_hz");
  rejects([](auto& o) { o.min_fraction = 1.5; }, "min_fraction");
  rejects([](auto& o) { o.tries = 0; }, "tries");
  rejects([](auto& o) { o.calibration.reference_imu = -1; }, "reference_imu");
  CalibrationFlowOptions o;
  o.hold_s = 1.5;
  o.imu_rate_hz = 100;
  EXPECT_EQ(o.calibration_options().samples, 150);
  EXPECT_EQ(o.calibration_options().min_samples, 75);
}

}  // namespace
}  // namespace robustcap::live
