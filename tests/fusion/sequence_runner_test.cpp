// fusion::sequence_runner: the sensor file read into a recording, the estimator stepped over it and
// the result file written. Running a sequence twice on one estimator gives the same result (the
// runner starts a new sequence), vision off means confidence 0 and IMU-only regimes, the result
// file round-trips, and malformed recordings and frames are refused naming the source and frame.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <limits>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/fusion/sequence_runner.h"

namespace robustcap::fusion {
namespace {

namespace fs = std::filesystem;
const fs::path kReference = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64";

// The sensor file of a reference sequence (architecture.md contract).
io::NpzFile reference_sensors(const std::string& sequence) {
  const io::NpzFile ref = io::read_npz(kReference / (sequence + ".npz"));
  io::NpzFile s("ref_" + sequence + ".npz");
  s.set("imu_ori", ref.at("oric"));
  s.set("imu_acc", ref.at("accc"));
  s.set("kp2d", ref.at("j2dc"));
  s.set("gravity", ref.at("gravityc"));
  s.set("fps", io::NpyArray::scalar_f64(60.0));
  s.set("first_frame", io::NpyArray::scalar_bool(true));
  return s;
}

class SequenceRunner : public ::testing::Test {
 protected:
  MethodWeights weights = MethodWeights::load(kReference / "weights.pt");
  body::BodyModel body = body::BodyModel::default_body();
};

TEST_F(SequenceRunner, SecondRunOnTheSameEstimatorRepeatsTheFirst) {
  const SensorRecording rec = read_sensor_recording(reference_sensors("seq_a_first_frame"));
  ASSERT_GT(rec.frames, 10);
  ASSERT_TRUE(rec.gravity.has_value());
  Estimator estimator(weights, body);
  SequenceResult a, b;
  run_sequence(estimator, rec, a);
  run_sequence(estimator, rec, b);
  EXPECT_EQ(a.frames, rec.frames);
  EXPECT_EQ(a.pose, b.pose);
  EXPECT_EQ(a.p_camera_root, b.p_camera_root);
  EXPECT_EQ(a.confidence, b.confidence);
  const auto counts = a.regime_counts();
  EXPECT_EQ(counts[0] + counts[1] + counts[2], rec.frames);
  // The regime follows the confidence and the default thresholds.
  for (int t = 1; t < a.frames; ++t) {
    const ConfidenceRegime want = a.confidence[t] >= 0.8f  ? ConfidenceRegime::kHigh
                                  : a.confidence[t] > 0.7f ? ConfidenceRegime::kLerp
                                                           : ConfidenceRegime::kLow;
    EXPECT_EQ(a.regime[t], want) << "frame " << t << " confidence " << a.confidence[t];
  }
}

TEST_F(SequenceRunner, VisionOffIsImuOnly) {
  SensorRecording rec = read_sensor_recording(reference_sensors("seq_a_first_frame"));
  disable_vision(rec);
  for (std::size_t i = 2; i < rec.kp2d.size(); i += 3) ASSERT_EQ(rec.kp2d[i], 0.0f);
  Estimator estimator(weights, body);
  SequenceResult r;
  run_sequence(estimator, rec, r);
  EXPECT_EQ(r.regime_counts()[static_cast<int>(ConfidenceRegime::kLow)], r.frames);
}

TEST_F(SequenceRunner, ResultFileRoundTrips) {
  const SensorRecording rec = read_sensor_recording(reference_sensors("seq_b_first_tran"));
  Estimator estimator(weights, body);
  SequenceResult r;
  int reports = 0;
  SequenceProgress progress{5, [&](int done, int total) {
                              ++reports;
                              EXPECT_EQ(total, rec.frames);
                              EXPECT_EQ(done % 5, 0);
                            }};
  run_sequence(estimator, rec, r, progress);
  EXPECT_EQ(reports, rec.frames / 5);
  const fs::path path = fs::temp_directory_path() / ("robustcap_runner_" + std::to_string(::getpid()) + ".npz");
  write_result_file(path, r);
  const io::NpzFile f = io::read_npz(path);
  fs::remove(path);
  const auto pose = f.at_shape("pose", {r.frames, 24, 3, 3}).to_f32();
  const auto tran = f.at_shape("tran", {r.frames, 3}).to_f32();
  const auto contact = f.at_shape("contact", {r.frames, 2}).to_f32();
  EXPECT_EQ(f.at_shape("confidence", {r.frames}).to_f32(), r.confidence);
  const int t = r.frames - 1, j = 17;
  for (int k = 0; k < 9; ++k) EXPECT_EQ(pose[(t * 24 + j) * 9 + k], r.pose[t * 24 + j](k / 3, k % 3));
  for (int d = 0; d < 3; ++d) EXPECT_EQ(tran[t * 3 + d], r.p_camera_root[t][d]);
  EXPECT_EQ(contact[t * 2 + 1], r.contact[t][1]);
}

std::string error_of(const io::NpzFile& npz) {
  try {
    read_sensor_recording(npz);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST_F(SequenceRunner, MalformedFilesAreNamed) {
  io::NpzFile s = reference_sensors("seq_a_first_frame");
  s.set("fps", io::NpyArray::scalar_f64(30.0));
  EXPECT_NE(error_of(s).find("fps: expected 60"), std::string::npos) << error_of(s);
  s = reference_sensors("seq_a_first_frame");
  s.set("gravity", io::NpyArray::from_f32({3}, std::vector<float>{0.0f, 2.0f, 0.0f}));
  EXPECT_NE(error_of(s).find("gravity: expected a unit vector, got norm 2"), std::string::npos) << error_of(s);
  s = reference_sensors("seq_a_first_frame");
  auto kp = s.at("kp2d").to_f32();
  kp[(3 * 33 + 4) * 3 + 2] = 1.5f;
  s.set("kp2d", io::NpyArray::from_f32(s.at("kp2d").shape, kp));
  EXPECT_NE(error_of(s).find("ref_seq_a_first_frame.npz: kp2d frame 3 landmark 4: expected a confidence in [0,1], got 1.5"),
            std::string::npos)
      << error_of(s);
}

// Per-frame gravity (a moving camera): each frame's gravity is set before its step, exactly as
// stepping the estimator by hand; a constant one gives the run with `gravity`.
TEST_F(SequenceRunner, PerFrameGravityIsSetBeforeEachStep) {
  SensorRecording rec = read_sensor_recording(reference_sensors("seq_a_first_frame"));
  Estimator estimator(weights, body);
  SequenceResult constant, per_frame;
  run_sequence(estimator, rec, constant);
  SensorRecording moving = rec;
  moving.gravity_per_frame.assign(static_cast<std::size_t>(rec.frames), *rec.gravity);
  moving.gravity.reset();
  run_sequence(estimator, moving, per_frame);
  EXPECT_EQ(per_frame.pose, constant.pose);
  EXPECT_EQ(per_frame.p_camera_root, constant.p_camera_root);

  const Mat3f tilt = math::axis_angle_to_matrix<float>(Vec3f(0.0f, 0.0f, 0.002f));
  for (int t = 1; t < rec.frames; ++t) moving.gravity_per_frame[t] = (tilt * moving.gravity_per_frame[t - 1]).normalized();
  run_sequence(estimator, moving, per_frame);
  Estimator by_hand(weights, body);
  SensorFrame frame;
  FrameOptions fo;
  Estimate e;
  for (int t = 0; t < rec.frames; ++t) {
    for (int n = 0; n < 33; ++n)
      for (int d = 0; d < 3; ++d) frame.kp2d[n][d] = rec.kp2d[(t * 33 + n) * 3 + d];
    for (int i = 0; i < 6; ++i) {
      for (int d = 0; d < 3; ++d) frame.acc_camera[i][d] = rec.imu_acc[(t * 6 + i) * 3 + d];
      for (int k = 0; k < 9; ++k) frame.camera_R_bone[i](k / 3, k % 3) = rec.imu_ori[(t * 6 + i) * 9 + k];
    }
    fo.first_frame = t == 0 && rec.first_frame;
    by_hand.set_gravity(moving.gravity_per_frame[t]);
    ASSERT_TRUE(by_hand.step(frame, fo, e).ok());
    ASSERT_EQ(e.p_camera_root, per_frame.p_camera_root[t]) << "frame " << t;
  }
  EXPECT_NE(per_frame.p_camera_root, constant.p_camera_root) << "the tilting gravity changed nothing";

  moving.gravity_per_frame.pop_back();
  try {
    run_sequence(estimator, moving, per_frame);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(std::string(e.what()).find("gravity_per_frame: expected"), std::string::npos) << e.what();
  }
}

TEST_F(SequenceRunner, InconsistentRecordingAndBadFrameAreNamed) {
  SensorRecording rec = read_sensor_recording(reference_sensors("seq_a_first_frame"));
  Estimator estimator(weights, body);
  SequenceResult r;
  SensorRecording short_acc = rec;
  short_acc.imu_acc.resize(short_acc.imu_acc.size() - 3);
  EXPECT_THROW(run_sequence(estimator, short_acc, r), Error);
  // A recording edited after reading: the estimator's own check stops it at that frame.
  rec.imu_acc[(7 * 6 + 2) * 3] = std::numeric_limits<float>::quiet_NaN();
  try {
    run_sequence(estimator, rec, r);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ref_seq_a_first_frame.npz: frame 7"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace robustcap::fusion
