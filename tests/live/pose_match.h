#pragma once
// The live path's poses against `robustcap run` on the same synthesised motion, whatever sensor
// source carries the readings (slimevr_test.cpp, dot_poses_test.cpp): a synthesised walk, the rig
// calibration that makes its IMUs what six calibrated sensors would report, the hub and the live
// engine stepped on a clock the test drives, and the comparison with fusion::run_sequence.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <random>
#include <span>
#include <vector>

#include "live/synthesised_walk.h"
#include "live/synthetic_imu_rig.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/live/calibration.h"
#include "robustcap/live/engine.h"
#include "robustcap/live/packets.h"
#include "robustcap/live/sensor_hub.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::live::testing {

inline const fusion::MethodWeights& reference_weights() {
  static const fusion::MethodWeights w =
      fusion::MethodWeights::load(std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt");
  return w;
}

// The recording `robustcap run` reads for a synthesised sequence.
inline fusion::SensorRecording recording_of(const synth::SensorSequence& s) {
  fusion::SensorRecording r;
  r.source = "synthesised";
  r.frames = s.frames;
  for (const Mat3f& R : s.imu_ori)
    for (int k = 0; k < 9; ++k) r.imu_ori.push_back(R(k / 3, k % 3));
  for (const Vec3f& a : s.imu_acc) r.imu_acc.insert(r.imu_acc.end(), {a.x(), a.y(), a.z()});
  for (const Vec3f& k : s.kp2d) r.kp2d.insert(r.kp2d.end(), {k.x(), k.y(), k.z()});
  r.gravity = s.gravity;
  return r;
}

inline synth::SensorSequence synthesised_walk(int frames) { return synthesised_walk(frames, 11); }

struct PoseErrors {
  double max_angle_deg = 0, mean_angle_deg = 0, max_root_m = 0;
};

// A rig whose inertial frame is consistent with the sequence's gravity (camera_R_model is the
// camera's camera_R_world), each sensor mounted on its bone at random: what each sensor reports for
// a frame of the sequence, and the calibration that maps it back.
struct CalibratedSensors {
  Mat3f camera_R_inertial;
  Calibration calibration;
  CalibratedSensors(const synth::SensorSequence& seq, std::mt19937_64& rng) {
    camera_R_inertial = random_rotation(rng);
    calibration.camera_R_inertial = camera_R_inertial;
    calibration.model_R_inertial = seq.camera.camera_R_world.transpose() * camera_R_inertial;
    for (int i = 0; i < body::kNumImus; ++i) calibration.sensor_R_bone[i] = random_rotation(rng);
    EXPECT_LT((calibration.gravity_camera() - seq.gravity).norm(), 1e-5f);
  }
  // Sensor i's orientation at `frame`: sensor frame -> inertial frame.
  Mat3f inertial_R_sensor(const synth::SensorSequence& seq, int frame, int i) const {
    return camera_R_inertial.transpose() * seq.imu_ori[frame * body::kNumImus + i] * calibration.sensor_R_bone[i].transpose();
  }
  // Sensor i's acceleration at `frame` in the inertial frame, m/s^2 (gravity removed, as synthesised).
  Vec3f acc_inertial(const synth::SensorSequence& seq, int frame, int i) const {
    return camera_R_inertial.transpose() * seq.imu_acc[frame * body::kNumImus + i];
  }
};

// Steps `hub` and a live engine on `calibration` on a clock the test drives, in 1 us ticks from the
// first step (delay_s behind the clock: at t0_ns exactly). Reading (frame k, sensor i) is handed to
// `send` once the clock reaches arrival_ns[k * kNumImus + i]; frame k's keypoints go in just before
// the step of frame k's time (t0_ns + k period; a camera frame per IMU frame, as `run`). Returns the
// engine's poses, one per frame.
inline std::vector<PoseFrame> live_poses(const synth::SensorSequence& seq, SensorHub& hub, const Calibration& calibration,
                                         std::int64_t t0_ns, std::span<const std::int64_t> arrival_ns,
                                         const std::function<void(int frame, int i, std::int64_t arrival_ns)>& send) {
  constexpr std::int64_t kPeriod = 16'666'667;
  LiveEngine engine(reference_weights(), default_body_model(), calibration);
  std::vector<PoseFrame> poses;
  Packet step, kp;
  kp.type = PacketType::kKeypoints;
  PoseFrame pose;
  HandleResult result;
  bool expire = false;
  int next_frame = 0;
  const std::int64_t delay = static_cast<std::int64_t>(hub.options().delay_s * 1e9);
  std::array<int, body::kNumImus> fed{};
  for (std::int64_t now = t0_ns + delay; now < t0_ns + seq.frames * kPeriod + delay; now += 1000) {
    for (int i = 0; i < body::kNumImus; ++i) {
      while (fed[i] < seq.frames && arrival_ns[fed[i] * body::kNumImus + i] <= now) {
        send(fed[i], i, arrival_ns[fed[i] * body::kNumImus + i]);
        ++fed[i];
      }
    }
    for (StepResult r; (r = hub.step(now, step, expire)) != StepResult::kNotDue;) {
      if (r != StepResult::kStep) continue;
      // The step at frame k's time: frame k's keypoints first.
      const int k = static_cast<int>(std::llround(static_cast<double>(step.t_ns - t0_ns) / static_cast<double>(kPeriod)));
      if (k < 0 || k >= seq.frames) continue;
      if (k != next_frame) {
        ADD_FAILURE() << "step for frame " << k << ", expected " << next_frame;
      }
      next_frame = k + 1;
      for (int n = 0; n < body::kNumLandmarks; ++n) {
        const Vec3f& v = seq.kp2d[k * body::kNumLandmarks + n];
        kp.keypoints[n] = {v.x(), v.y(), v.z()};
      }
      EXPECT_TRUE(engine.handle(kp, pose, result).ok());
      const Status st = engine.handle(step, pose, result);
      EXPECT_TRUE(st.ok()) << st.message();
      if (st.ok() && result == HandleResult::kPose) poses.push_back(pose);
    }
  }
  EXPECT_EQ(static_cast<int>(poses.size()), seq.frames);
  return poses;
}

// The live poses against run_sequence on the sequence itself (what `robustcap run --live` computes):
// every joint's local rotation and the root position, frame by frame from `first_frame` on.
inline PoseErrors against_run(const synth::SensorSequence& seq, const std::vector<PoseFrame>& poses, int first_frame = 0) {
  fusion::EstimatorOptions o = fusion::EstimatorOptions::live_values();
  o.camera_gravity = seq.gravity;
  fusion::Estimator estimator(reference_weights(), default_body_model(), o);
  fusion::SequenceResult run;
  fusion::run_sequence(estimator, recording_of(seq), run);
  PoseErrors e;
  const int frames = std::min(run.frames, static_cast<int>(poses.size()));
  double sum = 0;
  for (int t = first_frame; t < frames; ++t) {
    for (int j = 0; j < body::kNumJoints; ++j) {
      const double a = angle_deg(poses[t].local_rotations[j], run.pose[t * body::kNumJoints + j]);
      e.max_angle_deg = std::max(e.max_angle_deg, a);
      sum += a;
    }
    e.max_root_m = std::max(e.max_root_m, static_cast<double>((poses[t].p_camera_root - run.p_camera_root[t]).norm()));
  }
  e.mean_angle_deg = sum / std::max(1, (frames - first_frame) * body::kNumJoints);
  return e;
}

}  // namespace robustcap::live::testing
