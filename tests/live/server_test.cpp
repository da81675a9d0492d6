// The server in-process on loopback: a flood of malformed, oversized and non-finite packets mixed
// with a valid stream loses no valid frame and leaves the server running; the per-packet path
// allocates nothing; packet parsing by encoding; the engine holds keypoints and dropped-out IMUs;
// subjects are independent.
#include "robustcap/live/server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <optional>
#include <random>
#include <thread>

#include <nlohmann/json.hpp>

#include "live/synthesised_walk.h"
#include "robustcap/live/packets.h"
#include "robustcap/live/simulated_rig.h"
#include "robustcap/synth/procedural_motion.h"
#include "support/alloc_counter.h"
// The counting operator new of live_tests (once per test executable).
#include "support/alloc_counter_replacement.h"

namespace robustcap::live {
namespace {

using ::testing::HasSubstr;
const std::filesystem::path kWeights = std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt";

const fusion::MethodWeights& weights() {
  static const fusion::MethodWeights w = fusion::MethodWeights::load(kWeights);
  return w;
}
const body::BodyModel& model() {
  static const body::BodyModel b = body::BodyModel::default_body();
  return b;
}


Packet imu_packet(const synth::SensorSequence& s, int t) {
  Packet p;
  p.type = PacketType::kImu;
  fill_frame_packet(s, t, p);
  return p;
}

TEST(Packets, EveryEncodingRoundTrips) {
  const auto s = testing::synthesised_walk(4, 3);
  Packet p = imu_packet(s, 2), q;
  p.subject = 3;
  p.t_ns = 1234567890123LL;
  std::vector<std::uint8_t> buf(1024);
  const std::size_t n = encode_imu_binary(p, buf);
  ASSERT_EQ(n, kBinaryImuCameraBytes);
  ASSERT_TRUE(parse_packet(std::span(buf.data(), n), q).ok());
  EXPECT_EQ(q.type, PacketType::kImu);
  EXPECT_EQ(q.subject, 3);
  EXPECT_EQ(q.t_ns, 1234567890123LL);
  EXPECT_EQ(q.imu.camera_R_bone[4], p.imu.camera_R_bone[4]);
  const std::string j = encode_imu_json(p);
  Packet r;
  ASSERT_TRUE(parse_packet(std::span(reinterpret_cast<const std::uint8_t*>(j.data()), j.size()), r).ok());
  EXPECT_EQ(r.imu.camera_R_bone[1], p.imu.camera_R_bone[1]);  // 9 digits: exact
  EXPECT_EQ(r.imu.acc_camera[5], p.imu.acc_camera[5]);
  const std::string k = encode_keypoints_json(p);
  ASSERT_TRUE(parse_packet(std::span(reinterpret_cast<const std::uint8_t*>(k.data()), k.size()), r).ok());
  EXPECT_EQ(r.type, PacketType::kKeypoints);
  EXPECT_EQ(r.keypoints[17], p.keypoints[17]);
  const std::string a = encode_authors_ascii(p);
  ASSERT_TRUE(parse_packet(std::span(reinterpret_cast<const std::uint8_t*>(a.data()), a.size()), r).ok());
  EXPECT_EQ(r.type, PacketType::kAuthorsFrame);
  EXPECT_EQ(r.imu.camera_R_bone[0], p.imu.camera_R_bone[0]);
  EXPECT_EQ(r.camera_R_model, p.camera_R_model);
  // The capture page's form: image-normalised landmarks with K and the image size.
  const std::string mp =
      R"({"type":"keypoints","space":"normalized","K":[[500,0,320],[0,500,240],[0,0,1]],"image_size":[640,480],"landmarks":[)" +
      [] {
        std::string l;
        for (int n = 0; n < 33; ++n) l += std::string(n ? "," : "") + "[0.75,0.25,0.5]";
        return l;
      }() + "]}";
  ASSERT_TRUE(parse_packet(std::span(reinterpret_cast<const std::uint8_t*>(mp.data()), mp.size()), r).ok());
  EXPECT_FLOAT_EQ(r.keypoints[0][0], (0.75f * 640 - 320) / 500);
  EXPECT_FLOAT_EQ(r.keypoints[0][1], (0.25f * 480 - 240) / 500);
}

Status parse_text(const std::string& s, Packet& p) {
  return parse_packet(std::span(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()), p);
}

TEST(Packets, MalformedAndInvalidAreNamed) {
  Packet p;
  EXPECT_THAT(std::string(parse_text("", p).message()), HasSubstr("empty"));
  EXPECT_THAT(std::string(parse_text("{\"type\":\"imu\"", p).message()), HasSubstr("expected an object"));
  EXPECT_THAT(std::string(parse_text("{\"type\":\"dance\"}", p).message()), HasSubstr("type: expected"));
  EXPECT_THAT(std::string(parse_text("{\"type\":\"imu\",\"R\":[1],\"acc\":[1]}", p).message()), HasSubstr("6 entries"));
  EXPECT_THAT(std::string(parse_text("1,2#3#4#5", p).message()), HasSubstr("UV: expected 99"));
  EXPECT_THAT(std::string(parse_text("1#2", p).message()), HasSubstr("4 '#'-separated fields, got 2"));
  const auto s = testing::synthesised_walk(2, 3);
  Packet good = imu_packet(s, 1);
  std::vector<std::uint8_t> buf(1024);
  std::size_t n = encode_imu_binary(good, buf);
  EXPECT_EQ(parse_packet(std::span(buf.data(), n - 1), p).kind(), ErrorKind::kFormat);  // truncated
  good.imu.acc_camera[2].y() = std::nanf("");
  n = encode_imu_binary(good, buf);
  Status st = parse_packet(std::span(buf.data(), n), p);
  EXPECT_EQ(st.kind(), ErrorKind::kValue);
  EXPECT_THAT(std::string(st.message()), HasSubstr("imu 2 acc"));
  good = imu_packet(s, 1);
  good.imu.camera_R_bone[4] *= 2.0f;
  n = encode_imu_binary(good, buf);
  EXPECT_THAT(std::string(parse_packet(std::span(buf.data(), n), p).message()), HasSubstr("imu 4 R: expected a rotation"));
  good = imu_packet(s, 1);
  good.keypoints[7][2] = 1.5f;
  n = encode_keypoints_binary(good, buf);
  EXPECT_THAT(std::string(parse_packet(std::span(buf.data(), n), p).message()), HasSubstr("landmark 7: expected a visibility"));
  buf[4] = 9;
  EXPECT_THAT(std::string(parse_packet(std::span(buf.data(), n), p).message()), HasSubstr("expected type 1, 2 or 3"));
}

TEST(Engine, HoldsKeypointsAndDroppedImusAndKeepsSubjectsApart) {
  const auto s = testing::synthesised_walk(6, 3);
  EngineOptions o;
  o.max_subjects = 2;
  LiveEngine engine(weights(), model(), std::nullopt, o);
  PoseFrame out;
  HandleResult r;
  Packet p = imu_packet(s, 0);
  p.imu.present[3] = false;  // never seen: refused
  EXPECT_EQ(engine.handle(p, out, r).kind(), ErrorKind::kMissing);
  p = imu_packet(s, 0);
  p.subject = 2;
  EXPECT_THAT(std::string(engine.handle(p, out, r).message()), HasSubstr("subject 2: expected 0..1"));
  p.subject = 1;
  { const Status st = engine.handle(p, out, r); ASSERT_TRUE(st.ok()) << st.message(); }
  EXPECT_EQ(r, HandleResult::kPose);
  EXPECT_EQ(engine.frames(1), 1u);
  EXPECT_EQ(engine.frames(0), 0u);
  p.type = PacketType::kKeypoints;
  ASSERT_TRUE(engine.handle(p, out, r).ok());
  EXPECT_EQ(r, HandleResult::kAbsorbed);
  Packet inertial = imu_packet(s, 1);
  inertial.imu.kind = ImuFrameKind::kInertial;
  inertial.imu.raw.present.fill(true);
  for (auto& q : inertial.imu.raw.inertial_q_sensor) q = Vec4f(1, 0, 0, 0);
  EXPECT_EQ(engine.handle(inertial, out, r).kind(), ErrorKind::kUsage);  // no calibration
}

// Parse, engine and outputs (VMC on) for binary and for JSON packets (the capture page's), with a
// rejected packet now and then: nothing allocates once the first frames have run.
class ServerPacketPath : public ::testing::TestWithParam<bool> {};

TEST_P(ServerPacketPath, AllocatesNothingAfterTheFirstFrames) {
  const bool json = GetParam();
  const int frames = 40, warm_up = 5;
  const auto seq = testing::synthesised_walk(frames, 3);
  // Every packet encoded up front: the encoders of the JSON form allocate, the server must not.
  std::vector<std::vector<std::uint8_t>> packets;
  std::vector<bool> valid;
  const auto add = [&](Packet p, bool ok) {
    std::vector<std::uint8_t> b(1024);
    std::string text;
    switch (p.type) {
      case PacketType::kImu: json ? void(text = encode_imu_json(p)) : b.resize(encode_imu_binary(p, b)); break;
      case PacketType::kKeypoints: json ? void(text = encode_keypoints_json(p)) : b.resize(encode_keypoints_binary(p, b)); break;
      default: json ? void(text = encode_session_json(p)) : b.resize(encode_session_binary(p, b)); break;
    }
    if (json) b.assign(text.begin(), text.end());
    packets.push_back(std::move(b));
    valid.push_back(ok);
  };
  Packet session;
  session.type = PacketType::kSession;
  session.camera_R_model = seq.camera.camera_R_world;
  add(session, true);
  std::vector<std::size_t> first_of_frame;
  int rejected = 0;
  for (int t = 0; t < frames; ++t) {
    first_of_frame.push_back(packets.size());
    Packet p = imu_packet(seq, t);
    p.type = PacketType::kKeypoints;
    add(p, true);
    p.type = PacketType::kImu;
    if (t % 7 == 3) {  // a scaled rotation: rejected (kValue), then the good packet
      Packet bad = p;
      bad.imu.camera_R_bone[2] *= 2.0f;
      add(bad, false);
      ++rejected;
    }
    add(p, true);
  }

  ServerOptions so;
  so.udp_port = -1;
  so.http_port = -1;
  so.unity_port = -1;
  so.vmc_target = "127.0.0.1:39539";  // UDP: sent whether or not anything listens
  so.quiet = true;
  Server server(weights(), model(), std::nullopt, EngineOptions{}, so);
  server.start();
  std::optional<test::AllocationCounter> counter;
  for (std::size_t k = 0; k < packets.size(); ++k) {
    if (k == first_of_frame[warm_up]) counter.emplace();
    const Status st = server.submit(packets[k], json ? Transport::kWebSocket : Transport::kUdp);
    ASSERT_EQ(st.ok(), valid[k]) << "packet " << k << ": " << st.message();
  }
  ASSERT_TRUE(counter.has_value());
  EXPECT_EQ(counter->allocations(), 0) << "allocations in " << frames - warm_up << " frames";
  EXPECT_EQ(server.counters().poses.load(), static_cast<std::uint64_t>(frames));
  EXPECT_EQ(server.counters().dropped_invalid.load(), static_cast<std::uint64_t>(rejected));
}

INSTANTIATE_TEST_SUITE_P(Encodings, ServerPacketPath, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Json" : "Binary"; });

TEST(Server, FloodOfBadPacketsLosesNoValidFrame) {
  const int frames = 90;
  const auto seq = testing::synthesised_walk(frames, 3);
  ServerOptions so;
  so.udp_port = 0;
  so.http_port = -1;
  so.unity_port = -1;
  so.max_packet_bytes = 2048;
  so.quiet = true;
  Server server(weights(), model(), std::nullopt, EngineOptions{}, so);
  server.start();
  ASSERT_GT(server.udp_port(), 0);
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<std::uint16_t>(server.udp_port()));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const auto send = [&](const void* d, std::size_t n) {
    ::sendto(fd, d, n, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  };
  std::mt19937_64 rng(8);
  std::vector<std::uint8_t> buf(1024), junk(4000);
  int oversize = 0, malformed = 0, invalid = 0;
  Packet session;
  session.camera_R_model = seq.camera.camera_R_world;
  send(buf.data(), encode_session_binary(session, buf));
  for (int t = 0; t < frames; ++t) {
    // Three bad packets before each valid one: random bytes, an oversized datagram, a truncated
    // packet, a NaN, and a JSON document cut short, in turn.
    for (int k = 0; k < 3; ++k) {
      switch ((t * 3 + k) % 5) {
        case 0: {
          for (auto& b : junk) b = static_cast<std::uint8_t>(rng());
          junk[0] = 'x';
          send(junk.data(), 100 + rng() % 500);
          ++malformed;
          break;
        }
        case 1:
          send(junk.data(), 3000);
          ++oversize;
          break;
        case 2: {
          const std::size_t n = encode_imu_binary(imu_packet(seq, t), buf);
          send(buf.data(), n - 7);
          ++malformed;
          break;
        }
        case 3: {
          Packet bad = imu_packet(seq, t);
          bad.imu.camera_R_bone[1](0, 0) = std::numeric_limits<float>::infinity();
          send(buf.data(), encode_imu_binary(bad, buf));
          ++invalid;
          break;
        }
        default: {
          const std::string j = encode_imu_json(imu_packet(seq, t));
          send(j.data(), j.size() / 2);
          ++malformed;
        }
      }
    }
    Packet p = imu_packet(seq, t);
    if (t % 2 == 0) send(buf.data(), encode_keypoints_binary(p, buf));
    send(buf.data(), encode_imu_binary(p, buf));
    std::this_thread::sleep_for(std::chrono::microseconds(300));
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (server.counters().poses.load() < static_cast<std::uint64_t>(frames) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ::close(fd);
  EXPECT_EQ(server.counters().poses.load(), static_cast<std::uint64_t>(frames));
  EXPECT_EQ(server.counters().dropped_oversize.load(), static_cast<std::uint64_t>(oversize));
  EXPECT_EQ(server.counters().dropped_malformed.load(), static_cast<std::uint64_t>(malformed));
  EXPECT_EQ(server.counters().dropped_invalid.load(), static_cast<std::uint64_t>(invalid));
  const auto stats = server.stats_json();
  EXPECT_EQ(stats["dropped"]["oversize"].get<int>(), oversize);
  EXPECT_THAT(server.stats_line(), HasSubstr(std::to_string(frames) + " poses"));
  // Still serving after the flood.
  const std::string j = encode_session_json(session);
  EXPECT_TRUE(server.submit(std::span(reinterpret_cast<const std::uint8_t*>(j.data()), j.size()), Transport::kWebSocket).ok());
  server.stop();
}

}  // namespace
}  // namespace robustcap::live
