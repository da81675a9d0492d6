// A take started in the middle of a session stands alone: the server starts every subject afresh
// and records the session packets in effect first, so read_take's replay of the file alone gives the
// recorded poses bit for bit, and the estimator run over its sensor frames (what `run --live` does)
// gives them again. A second subject that joined the take (sending image-normalised keypoints with
// its K, as the capture page does) gets its own sequence and keeps that K; the summary counts what
// the file holds without weights.
#include "robustcap/live/take.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <unistd.h>

#include "live/synthesised_walk.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/live/server.h"
#include "robustcap/live/simulated_rig.h"
#include "robustcap/synth/procedural_motion.h"
#include "synthetic_imu_rig.h"

namespace robustcap::live {
namespace {

const std::filesystem::path kWeights = std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt";


struct Sender {
  Server& server;
  std::vector<std::uint8_t> buf = std::vector<std::uint8_t>(2048);
  void session(const synth::SensorSequence& s, std::uint16_t subject) {
    Packet p;
    p.type = PacketType::kSession;
    p.subject = subject;
    p.camera_R_model = s.camera.camera_R_world;
    ASSERT_TRUE(server.submit(std::span(buf.data(), encode_session_binary(p, buf)), Transport::kUdp).ok());
  }
  // Keypoints as the capture page sends them: image-normalised, with its K and image size.
  static std::string normalised_keypoints(const Packet& p, const Mat3f& K, float w, float h) {
    std::string j = "{\"type\":\"keypoints\",\"subject\":" + std::to_string(p.subject) + ",\"seq\":" +
                    std::to_string(p.sequence) + ",\"t_ns\":" + std::to_string(p.t_ns) + ",\"space\":\"normalized\",\"K\":[";
    for (int r = 0; r < 3; ++r)
      j += std::string(r ? "," : "") + "[" + std::to_string(K(r, 0)) + "," + std::to_string(K(r, 1)) + "," +
           std::to_string(K(r, 2)) + "]";
    j += "],\"image_size\":[" + std::to_string(w) + "," + std::to_string(h) + "],\"landmarks\":[";
    for (int n = 0; n < body::kNumLandmarks; ++n) {
      const auto& lm = p.keypoints[n];
      const float u = K(0, 0) * lm[0] + K(0, 2), v = K(1, 1) * lm[1] + K(1, 2);
      j += std::string(n ? "," : "") + "[" + std::to_string(u / w) + "," + std::to_string(v / h) + "," + std::to_string(lm[2]) + "]";
    }
    return j + "]}";
  }
  void frame(const synth::SensorSequence& s, int t, std::uint16_t subject, bool normalised = false) {
    Packet p;
    fill_frame_packet(s, t, p);
    p.subject = subject;
    p.t_ns = 1'000'000'000 + t * 16'666'667LL;
    if (t % 2 == 0) {
      p.type = PacketType::kKeypoints;
      if (normalised) {
        const std::string j = normalised_keypoints(p, s.camera.K, static_cast<float>(s.camera.width_px),
                                                   static_cast<float>(s.camera.height_px));
        ASSERT_TRUE(server.submit(std::span(reinterpret_cast<const std::uint8_t*>(j.data()), j.size()), Transport::kWebSocket).ok());
      } else {
        ASSERT_TRUE(server.submit(std::span(buf.data(), encode_keypoints_binary(p, buf)), Transport::kUdp).ok());
      }
    }
    p.type = PacketType::kImu;
    ASSERT_TRUE(server.submit(std::span(buf.data(), encode_imu_binary(p, buf)), Transport::kUdp).ok());
  }
};

TEST(Take, ATakeStartedMidSessionReplaysAndRunsAlone) {
  const fusion::MethodWeights weights = fusion::MethodWeights::load(kWeights);
  const body::BodyModel body = body::BodyModel::default_body();
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("robustcap_take_test_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const synth::SensorSequence a = testing::synthesised_walk(150, 3), b = testing::synthesised_walk(150, 8);

  ServerOptions so;
  so.udp_port = so.http_port = so.unity_port = -1;
  so.record_dir = dir.string();
  so.weights_name = "weights.pt";
  so.quiet = true;
  Server server(weights, body, std::nullopt, EngineOptions{}, so);
  server.start();
  Sender send{server};
  send.session(a, 0);
  send.session(b, 1);
  for (int t = 0; t < 60; ++t) send.frame(a, t, 0);  // before the take: the estimator has state
  const std::string file = server.start_take("mid session");
  for (int t = 60; t < 150; ++t) {
    send.frame(a, t, 0);
    if (t >= 100) send.frame(b, t, 1, true);  // subject 1 streams only from frame 100, as the capture page
  }
  const nlohmann::json stopped = server.stop_take();
  EXPECT_EQ(stopped["poses"], 90 + 50);
  EXPECT_THROW(server.stop_take(), Error);
  server.stop();

  const Take take = read_take(read_recording(file), weights, body);
  EXPECT_TRUE(take.replay.bit_exact());
  ASSERT_EQ(take.subjects.size(), 2u);
  EXPECT_EQ(take.header.name, "mid_session");
  const fusion::EstimatorOptions live = fusion::EstimatorOptions::live_values();
  for (const TakeSubject& s : take.subjects) {
    SCOPED_TRACE("subject " + std::to_string(s.subject));
    EXPECT_EQ(s.live.frames, s.subject == 0 ? 90 : 50);
    ASSERT_EQ(s.sensors.frames, s.live.frames);
    ASSERT_TRUE(s.sensors.gravity.has_value());
    const synth::SensorSequence& seq = s.subject == 0 ? a : b;
    EXPECT_LT((*s.sensors.gravity - seq.camera.camera_R_world * Vec3f(0, -1, 0)).norm(), 1e-6f);
    // The frames the estimator ran on, through a fresh estimator: the live poses bit for bit.
    fusion::EstimatorOptions o = live;
    o.camera_gravity = *s.sensors.gravity;
    fusion::Estimator estimator(weights, body, o);
    fusion::SequenceResult again;
    fusion::run_sequence(estimator, s.sensors, again);
    ASSERT_EQ(again.frames, s.live.frames);
    for (int t = 0; t < again.frames; ++t) {
      ASSERT_EQ(again.p_camera_root[t], s.live.p_camera_root[t]) << "frame " << t;
      for (int j = 0; j < body::kNumJoints; ++j)
        ASSERT_EQ(again.pose[t * body::kNumJoints + j], s.live.pose[t * body::kNumJoints + j]) << "frame " << t;
    }
    // Subject 1's keypoints came image-normalised: the take keeps the sender's K and image size.
    EXPECT_EQ(s.has_camera_K, s.subject == 1);
    if (s.subject == 1) {
      EXPECT_LT((s.camera_K - b.camera.K).cwiseAbs().maxCoeff(), 1e-3f);
      EXPECT_EQ(s.image_size_px[0], static_cast<float>(b.camera.width_px));
    }
    // The timestamps are the readings' (subject 0's take starts at its frame 60).
    EXPECT_EQ(s.t_ns.front(), 1'000'000'000 + (s.subject == 0 ? 60 : 100) * 16'666'667LL);
  }
  const TakeSummary summary = summarize_take(file);
  EXPECT_EQ(summary.name, "mid_session");
  EXPECT_EQ(summary.subjects, (std::vector<int>{0, 1}));
  EXPECT_EQ(summary.poses, 140u);
  EXPECT_DOUBLE_EQ(summary.duration_s, 1.5);
  EXPECT_EQ(summary.imu_packets, 140u);
  EXPECT_EQ(summary.session_packets, 2u);  // written at the take's start
  EXPECT_TRUE(summary.vision);
  EXPECT_TRUE(summary.camera_frame_imus);
  EXPECT_FALSE(summary.inertial);
  // A cut from 0.5 s: frames 30.. of subject 0, a new sequence for `run`.
  const TakeSubject cut = cut_take(take.subjects[0], 30, 1000);
  EXPECT_EQ(cut.live.frames, 60);
  EXPECT_EQ(cut.live.pose[0], take.subjects[0].live.pose[30 * body::kNumJoints]);
  EXPECT_TRUE(cut.sensors.first_frame);
  std::filesystem::remove_all(dir);
}

TEST(Take, ACalibratedTakeOfRawInertialReadingsExportsWhatTheEstimatorSaw) {
  const fusion::MethodWeights weights = fusion::MethodWeights::load(kWeights);
  const body::BodyModel body = body::BodyModel::default_body();
  std::mt19937_64 rng(21);
  const testing::Rig rig(rng);
  Calibration calibration;
  calibration.model_R_inertial = rig.model_R_inertial;
  calibration.camera_R_inertial = rig.camera_R_inertial;
  calibration.sensor_R_bone = rig.sensor_R_bone;
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("robustcap_take_test3_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  ServerOptions so;
  so.udp_port = so.http_port = so.unity_port = -1;
  so.record_dir = dir.string();
  so.quiet = true;
  Server server(weights, body, calibration, EngineOptions{}, so);
  server.start();
  const std::string file = server.start_take("inertial");
  std::vector<std::uint8_t> buf(1024);
  for (int t = 0; t < 80; ++t) {
    // The bones swing a little about the T-pose; every third reading misses the left forearm (held).
    std::array<Mat3f, body::kNumImus> model_R_bone;
    for (auto& R : model_R_bone) R = testing::jitter(rng, 10.0f);
    Packet p;
    p.type = PacketType::kImu;
    p.sequence = static_cast<std::uint32_t>(t);
    p.t_ns = 2'000'000'000 + t * 16'666'667LL;
    p.imu.kind = ImuFrameKind::kInertial;
    p.imu.raw = rig.frame(model_R_bone, rng, 0.5f, 0.1f);
    if (t % 3 == 2) p.imu.raw.present[0] = false;
    p.imu.present = p.imu.raw.present;
    ASSERT_TRUE(server.submit(std::span(buf.data(), encode_imu_binary(p, buf)), Transport::kUdp).ok()) << "frame " << t;
  }
  server.stop_take();
  server.stop();

  const Recording recording = read_recording(file);
  ASSERT_TRUE(recording.header.calibration.has_value());
  const Take take = read_take(recording, weights, body);
  ASSERT_EQ(take.subjects.size(), 1u);
  const TakeSubject& s = take.subjects[0];
  ASSERT_EQ(s.live.frames, 80);
  ASSERT_TRUE(s.sensors.gravity.has_value());
  EXPECT_LT((*s.sensors.gravity - calibration.gravity_camera()).norm(), 1e-6f);
  // The sensor frames are the calibrated camera-frame readings (held where absent): the estimator
  // over them gives the live poses bit for bit.
  fusion::EstimatorOptions o = fusion::EstimatorOptions::live_values();
  o.camera_gravity = *s.sensors.gravity;
  fusion::Estimator estimator(weights, body, o);
  fusion::SequenceResult again;
  fusion::run_sequence(estimator, s.sensors, again);
  for (int t = 0; t < 80; ++t)
    for (int j = 0; j < body::kNumJoints; ++j)
      ASSERT_EQ(again.pose[t * body::kNumJoints + j], s.live.pose[t * body::kNumJoints + j]) << "frame " << t;
  // A held IMU repeats its last calibrated reading.
  for (int k = 0; k < 9; ++k) EXPECT_EQ(s.sensors.imu_ori[2 * 54 + k], s.sensors.imu_ori[1 * 54 + k]);
  const TakeSummary summary = summarize_take(file);
  EXPECT_TRUE(summary.inertial);
  EXPECT_TRUE(summary.calibrated);
  EXPECT_FALSE(summary.vision);
  std::filesystem::remove_all(dir);
}

TEST(Take, TakesNeedARecordDirAndOneAtATime) {
  const fusion::MethodWeights weights = fusion::MethodWeights::load(kWeights);
  const body::BodyModel body = body::BodyModel::default_body();
  ServerOptions so;
  so.udp_port = so.http_port = so.unity_port = -1;
  so.quiet = true;
  {
    Server server(weights, body, std::nullopt, EngineOptions{}, so);
    EXPECT_THROW(server.start_take("x"), Error);
  }
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("robustcap_take_test2_" + std::to_string(::getpid()));
  so.record_dir = dir.string();
  Server server(weights, body, std::nullopt, EngineOptions{}, so);
  const std::string first = server.start_take("../../etc/x y");
  EXPECT_EQ(std::filesystem::path(first).parent_path(), dir) << "the name cannot leave the folder";
  EXPECT_EQ(std::filesystem::path(first).filename(), ".._.._etc_x_y.rec");
  EXPECT_THROW(server.start_take("again"), Error);
  EXPECT_THROW(server.start_calibration(), Error) << "no calibration while a take records";
  server.stop_take();
  so.record_path = (dir / "all.rec").string();
  EXPECT_THROW(so.validate(), Error) << "--record and --record-dir";
  std::filesystem::remove_all(dir);
}

TEST(Take, AHeaderFieldOfTheWrongTypeIsAFormatErrorNamingIt) {
  const auto file = [](const std::string& header) {
    std::vector<std::uint8_t> bytes = {'R', 'C', 'A', 'P', 'R', 'E', 'C', '1'};
    for (int k = 0; k < 4; ++k) bytes.push_back(static_cast<std::uint8_t>(header.size() >> (8 * k)));
    bytes.insert(bytes.end(), header.begin(), header.end());
    return bytes;
  };
  for (const auto& [header, expected] : std::vector<std::pair<std::string, std::string>>{
           {R"({"format":"robustcap-recording","version":1,"weights":5})", "t.rec: header weights: expected a string, got 5"},
           {R"({"format":"robustcap-recording","version":"1"})", "t.rec: header version: expected an integer"},
           {R"({"format":"robustcap-recording","version":1,"max_subjects":0})", "t.rec: header max_subjects: expected 1..64"},
           {R"({"format":"robustcap-recording","version":1,"name":["a"]})", "t.rec: header name: expected a string"}}) {
    try {
      (void)parse_recording(file(header), "t.rec");
      ADD_FAILURE() << header << " was accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::kFormat) << header;
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  }
  // A good header with no records: an empty take.
  const Recording empty = parse_recording(file(R"({"format":"robustcap-recording","version":1,"name":"x"})"), "t.rec");
  EXPECT_EQ(summarize_take(empty, "t").name, "x");
  EXPECT_EQ(summarize_take(empty, "t").poses, 0u);
}

}  // namespace
}  // namespace robustcap::live
