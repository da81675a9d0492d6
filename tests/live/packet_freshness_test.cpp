// Expiry on the packet path (packet_freshness.h): keypoints that stop arriving turn the estimator IMU
// only within keypoint_max_age_s, measured by arrival on the server's clock; the recording carries
// the switch as a packet, so it replays bit for bit without a clock; an IMU that stops appearing in
// the IMU packets is held, then reported missing.
#include "robustcap/live/packet_freshness.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <random>
#include <thread>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "live/synthesised_walk.h"
#include "robustcap/live/packets.h"
#include "robustcap/live/recording.h"
#include "robustcap/live/server.h"
#include "robustcap/live/simulated_rig.h"
#include "robustcap/synth/procedural_motion.h"
#include "support/alloc_counter.h"

namespace robustcap::live {
namespace {

constexpr std::int64_t kMs = 1'000'000;

const fusion::MethodWeights& weights() {
  static const fusion::MethodWeights w =
      fusion::MethodWeights::load(std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt");
  return w;
}
const body::BodyModel& model() {
  static const body::BodyModel b = body::BodyModel::default_body();
  return b;
}

TEST(PacketFreshness, KeypointsExpireOnceAfterTheLimitAndAbsentImusAreHeldThenMissing) {
  PacketFreshness f;  // 0.2 s, 0.05 s, 0.5 s
  std::array<bool, body::kNumImus> all{};
  all.fill(true);
  EXPECT_FALSE(f.state(0, 0).heard);
  EXPECT_EQ(f.state(0, 0).imu_state[0], SensorState::kWaiting);
  for (std::int64_t t = 0; t <= 1000 * kMs; t += 33 * kMs) {
    f.note_keypoints(0, t, true);
    EXPECT_FALSE(f.keypoints_expired(0, t + 16 * kMs));
  }
  const std::int64_t last = 990 * kMs;  // the last of the 33 ms grid up to 1 s
  EXPECT_EQ(f.state(0, last + 100 * kMs).keypoints, KeypointState::kLive);
  EXPECT_FALSE(f.keypoints_expired(0, last + 200 * kMs));  // at the limit: still live
  EXPECT_EQ(f.state(0, last + 201 * kMs).keypoints, KeypointState::kExpired);
  EXPECT_TRUE(f.keypoints_expired(0, last + 201 * kMs));
  EXPECT_FALSE(f.keypoints_expired(0, last + 300 * kMs));  // once
  EXPECT_EQ(f.state(0, last + 300 * kMs).keypoint_expiries, 1u);
  EXPECT_EQ(f.state(0, last + 300 * kMs).keypoints, KeypointState::kExpired);
  // Another subject is untouched; one out of range is ignored.
  EXPECT_EQ(f.state(1, last).keypoints, KeypointState::kNone);
  f.note_keypoints(7, last, true);
  EXPECT_FALSE(f.keypoints_expired(7, last + 1000 * kMs));
  // The camera comes back: live again, and a packet with nothing visible ends it without an expiry.
  f.note_keypoints(0, 2000 * kMs, true);
  EXPECT_EQ(f.state(0, 2010 * kMs).keypoints, KeypointState::kLive);
  f.note_keypoints(0, 2050 * kMs, false);
  EXPECT_EQ(f.state(0, 2060 * kMs).keypoints, KeypointState::kNone);
  EXPECT_FALSE(f.keypoints_expired(0, 3000 * kMs));
  // Another expiry (the sensor hub's packet of confidence 0, after the limit) is reported expired.
  f.note_keypoints(0, 4000 * kMs, true);
  f.note_keypoints(0, 4250 * kMs, false);
  EXPECT_EQ(f.state(0, 4260 * kMs).keypoints, KeypointState::kExpired);

  // IMU 2 drops out of the packets at 1 s.
  std::array<bool, body::kNumImus> without_2 = all;
  without_2[2] = false;
  for (std::int64_t t = 0; t <= 2000 * kMs; t += 16 * kMs) f.note_imus(0, t, t < 1000 * kMs ? all : without_2);
  const std::int64_t last_2 = 992 * kMs;
  EXPECT_EQ(f.state(0, last_2 + 40 * kMs).imu_state[2], SensorState::kLive);
  EXPECT_EQ(f.state(0, last_2 + 60 * kMs).imu_state[2], SensorState::kHeld);
  EXPECT_EQ(f.state(0, last_2 + 499 * kMs).imu_state[2], SensorState::kHeld);
  const SubjectFreshness gone = f.state(0, 2000 * kMs);
  EXPECT_EQ(gone.imu_state[2], SensorState::kMissing);
  EXPECT_NEAR(gone.imu_age_s[2], 1.008, 1e-9);
  EXPECT_EQ(gone.imu_state[0], SensorState::kLive);
  EXPECT_EQ(gone.imu_age_s[0], 0.0);

  PacketFreshnessOptions bad;
  bad.missing_after_s = 0.01;
  EXPECT_THROW(PacketFreshness{bad}, Error);
}


std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// A rig on the plain packet path at 60 Hz: a camera at 30 Hz for one second, then closed; IMU 2
// drops out of the IMU packets half a second later.
TEST(PacketPathExpiry, StoppedKeypointsGoImuOnlyWithinTheLimitAndReplayAndASilentImuIsReportedMissing) {
  const int frames = 150, camera_frames = 60, imu2_off = 90;
  const synth::SensorSequence seq = testing::synthesised_walk(frames, 5);
  const std::filesystem::path file =
      std::filesystem::path(ROBUSTCAP_BINARY_DIR) / ("packet_expiry_" + std::to_string(::getpid()) + ".rec");
  ServerOptions so;
  so.udp_port = -1;
  so.http_port = -1;
  so.unity_port = -1;
  so.quiet = true;
  so.record_path = file.string();
  Server server(weights(), model(), std::nullopt, EngineOptions{}, so);
  server.start();
  std::array<std::uint8_t, 1024> bytes;
  auto submit = [&](const Packet& p) {
    const std::size_t n = p.type == PacketType::kImu         ? encode_imu_binary(p, bytes)
                          : p.type == PacketType::kKeypoints ? encode_keypoints_binary(p, bytes)
                                                             : encode_session_binary(p, bytes);
    return server.submit(std::span<const std::uint8_t>(bytes.data(), n), Transport::kUdp);
  };
  Packet session;
  session.type = PacketType::kSession;
  session.camera_R_model = seq.camera.camera_R_world;
  ASSERT_TRUE(submit(session).ok());

  std::int64_t last_keypoints_ns = 0;
  nlohmann::json held_stats, camera_stats;
  std::int64_t expiry_allocations = -1;
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < frames; ++t) {
    std::this_thread::sleep_until(start + std::chrono::microseconds(16667 * t));
    Packet p;
    fill_frame_packet(seq, t, p);
    if (t < camera_frames && t % 2 == 0) {
      p.type = PacketType::kKeypoints;
      p.t_ns = steady_ns();
      ASSERT_TRUE(submit(p).ok());
      last_keypoints_ns = p.t_ns;
    }
    if (t == camera_frames - 1) camera_stats = server.stats_json();
    p.type = PacketType::kImu;
    if (t >= imu2_off) p.imu.present[2] = false;
    p.t_ns = steady_ns();
    // The step that expires the keypoints (and the ones around it) allocate nothing.
    const bool around_expiry = p.t_ns - last_keypoints_ns > 150 * kMs && p.t_ns - last_keypoints_ns < 300 * kMs;
    std::optional<test::AllocationCounter> counter;
    if (around_expiry) counter.emplace();
    ASSERT_TRUE(submit(p).ok()) << t;
    if (counter) expiry_allocations = std::max<std::int64_t>(expiry_allocations, counter->allocations());
    if (t == imu2_off + 6) held_stats = server.stats_json();  // 100 ms after IMU 2 went silent
  }
  const nlohmann::json end_stats = server.stats_json();
  server.stop();

  EXPECT_EQ(expiry_allocations, 0);
  ASSERT_EQ(camera_stats["streams"].size(), 1u) << camera_stats["streams"].dump();
  EXPECT_EQ(camera_stats["streams"][0]["keypoints"]["state"], "live");
  EXPECT_EQ(camera_stats["streams"][0]["imus"][2]["state"], "live");
  EXPECT_EQ(held_stats["streams"][0]["keypoints"]["state"], "expired");
  EXPECT_EQ(held_stats["streams"][0]["imus"][2]["state"], "held") << held_stats["streams"].dump();
  EXPECT_EQ(held_stats["streams"][0]["imus"][3]["state"], "live");
  const nlohmann::json& end = end_stats["streams"][0];
  EXPECT_EQ(end["keypoints"]["expiries"], 1);
  EXPECT_EQ(end["imus"][2]["site"], body::imu_name(2));
  EXPECT_EQ(end["imus"][2]["state"], "missing") << end.dump();
  EXPECT_GT(end["imus"][2]["age_ms"].get<double>(), 500.0);
  EXPECT_EQ(end["imus"][0]["state"], "live");
  EXPECT_EQ(server.counters().poses.load(), static_cast<std::uint64_t>(frames));  // the body goes on, IMU 2 held

  // Every pose up to the limit after the camera closed used its keypoints; every later one is IMU
  // only (confidence 0). The poses' times are their IMU packets' sending times, a few microseconds
  // before their arrival: 2 ms either side of the limit are not judged.
  const Recording recording = read_recording(file);
  std::filesystem::remove(file);
  int expiry_packets = 0, vision = 0, imu_only = 0;
  std::size_t expiry_record = 0;
  double first_imu_only_ms = -1;
  for (std::size_t k = 0; k < recording.records.size(); ++k) {
    const Recording::Record& r = recording.records[k];
    if (r.kind == RecordKind::kInput) {
      Packet p;
      if (parse_packet(r.payload, p).ok() && p.type == PacketType::kKeypoints && p.keypoints[0][2] == 0.0f) {
        ++expiry_packets;
        expiry_record = k;
      }
      continue;
    }
    PoseFrame f;
    deserialize_pose_frame(std::span<const std::uint8_t, kPoseFrameBytes>(r.payload.data(), kPoseFrameBytes), f);
    if (f.frame < 20) continue;  // the camera's first frames
    const double after_ms = static_cast<double>(f.t_ns - last_keypoints_ns) * 1e-6;
    if (after_ms < 200.0 - 2.0) {
      EXPECT_GT(f.confidence, 0.0f) << "pose " << f.frame << ", " << after_ms << " ms after the camera closed";
      ++vision;
    } else if (after_ms > 200.0 + 2.0) {
      EXPECT_EQ(f.confidence, 0.0f) << "pose " << f.frame << ", " << after_ms << " ms after the camera closed";
      ++imu_only;
    }
    if (f.confidence == 0.0f && first_imu_only_ms < 0) first_imu_only_ms = after_ms;
  }
  EXPECT_EQ(expiry_packets, 1);
  EXPECT_GT(vision, 40);
  EXPECT_GT(imu_only, 60);
  std::printf("camera closed: first IMU-only pose %.1f ms after the last keypoints arrived\n", first_imu_only_ms);

  // The recording replays bit for bit, with no clock: the expiry is one of its packets.
  const ReplayReport report = replay(recording, weights(), model());
  EXPECT_TRUE(report.bit_exact()) << report.mismatches << " mismatches, " << report.replayed_outputs << " of "
                                  << report.recorded_outputs << " poses";
  EXPECT_EQ(report.recorded_outputs, static_cast<std::uint64_t>(frames));
  // Without that packet the replay holds the last keypoints and differs from the session.
  Recording without = recording;
  without.records.erase(without.records.begin() + static_cast<std::ptrdiff_t>(expiry_record));
  EXPECT_GT(replay(without, weights(), model()).mismatches, 0u);
}

}  // namespace
}  // namespace robustcap::live
