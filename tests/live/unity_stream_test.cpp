// The authors' Unity stream (spec §10.6) from the server: a TCP client receives one
// "72 axis-angle,#tx,ty,tz$" record per pose, in order, none missing; decoded, each equals the pose
// an independent engine computes from the same packets (root orientation and translation in the
// model frame, translation relative to the first frame); a second client that disconnects midway
// does not disturb the first.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "robustcap/live/packets.h"
#include "robustcap/live/server.h"
#include "robustcap/live/simulated_rig.h"
#include "robustcap/live/vmc.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::live {
namespace {

const std::filesystem::path kWeights = std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt";

int connect_tcp(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  return ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 ? fd : -1;
}

TEST(UnityStream, EveryPoseArrivesInOrderAndDecodesToTheEnginesPose) {
  const fusion::MethodWeights weights = fusion::MethodWeights::load(kWeights);
  const body::BodyModel body = body::BodyModel::default_body();
  synth::WalkOptions wo;
  wo.frames = 60;
  const motion::Motion m = synth::make_walking_motion(wo);
  std::mt19937_64 rng(5);
  synth::PosedSequence posed;
  synth::pose_sequence(body, m, posed);
  const synth::Camera cam = synth::random_camera(synth::RandomCameraOptions{}, posed.joints, posed.joints[0], rng);
  synth::SensorSequence s;
  synth::synthesize_sensors(body, m, cam, {}, nullptr, synth::SensorSynthesisOptions{}, rng, s);
  const int frames = s.frames;

  ServerOptions so;
  so.udp_port = -1;
  so.http_port = -1;
  so.unity_port = 0;
  so.quiet = true;
  Server server(weights, body, std::nullopt, EngineOptions{}, so);
  server.start();
  ASSERT_GT(server.unity_port(), 0);
  const int client = connect_tcp(server.unity_port()), leaver = connect_tcp(server.unity_port());
  ASSERT_GE(client, 0);
  ASSERT_GE(leaver, 0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (server.counters().unity_clients.load() < 2 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(server.counters().unity_clients.load(), 2u);

  // The same packets into the server and into a reference engine.
  LiveEngine reference(weights, body, std::nullopt, EngineOptions{});
  std::vector<PoseFrame> expected;
  std::vector<std::uint8_t> buf(1024);
  PoseFrame pose;
  HandleResult result;
  const auto feed = [&](const Packet& p, std::size_t n) {
    ASSERT_TRUE(server.submit(std::span<const std::uint8_t>(buf.data(), n), Transport::kUdp).ok());
    ASSERT_TRUE(reference.handle(p, pose, result).ok());
    if (result == HandleResult::kPose) expected.push_back(pose);
  };
  Packet session;
  session.type = PacketType::kSession;
  session.camera_R_model = s.camera.camera_R_world;
  feed(session, encode_session_binary(session, buf));
  std::string stream;
  char chunk[65536];
  for (int t = 0; t < frames; ++t) {
    Packet p;
    fill_frame_packet(s, t, p);
    if (t % 2 == 0) {
      p.type = PacketType::kKeypoints;
      feed(p, encode_keypoints_binary(p, buf));
    }
    p.type = PacketType::kImu;
    feed(p, encode_imu_binary(p, buf));
    if (t == frames / 2) ::close(leaver);  // gone midway
    // Drain as we go so the server's non-blocking sends never meet a full socket buffer.
    pollfd pf{client, POLLIN, 0};
    while (::poll(&pf, 1, 0) > 0) {
      const ssize_t n = ::recv(client, chunk, sizeof chunk, 0);
      if (n <= 0) break;
      stream.append(chunk, static_cast<std::size_t>(n));
    }
  }
  ASSERT_EQ(static_cast<int>(expected.size()), frames);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (std::count(stream.begin(), stream.end(), '$') < frames && std::chrono::steady_clock::now() < until) {
    pollfd pf{client, POLLIN, 0};
    if (::poll(&pf, 1, 100) <= 0) continue;
    const ssize_t n = ::recv(client, chunk, sizeof chunk, 0);
    if (n <= 0) break;
    stream.append(chunk, static_cast<std::size_t>(n));
  }
  ::close(client);
  server.stop();
  EXPECT_EQ(server.counters().unity_clients.load(), 1u) << "the client that left is dropped";

  std::vector<std::string> records;
  std::stringstream ss(stream);
  for (std::string r; std::getline(ss, r, '$');) records.push_back(r);
  ASSERT_EQ(static_cast<int>(records.size()), frames);
  Mat3f R0;
  Vec3f origin;
  pose_in_model_frame(expected[0], R0, origin);
  for (int t = 0; t < frames; ++t) {
    const auto hash = records[t].find('#');
    ASSERT_NE(hash, std::string::npos) << "record " << t;
    std::vector<float> aa, tr;
    for (std::stringstream a(records[t].substr(0, hash)); a.good();) {
      std::string v;
      std::getline(a, v, ',');
      aa.push_back(std::strtof(v.c_str(), nullptr));
    }
    for (std::stringstream a(records[t].substr(hash + 1)); a.good();) {
      std::string v;
      std::getline(a, v, ',');
      tr.push_back(std::strtof(v.c_str(), nullptr));
    }
    ASSERT_EQ(aa.size(), 72u) << "record " << t;
    ASSERT_EQ(tr.size(), 3u) << "record " << t;
    Mat3f model_R_root;
    Vec3f p_model;
    pose_in_model_frame(expected[t], model_R_root, p_model);
    for (int j = 0; j < body::kNumJoints; ++j) {
      const Mat3f R = math::axis_angle_to_matrix(Vec3f(aa[3 * j], aa[3 * j + 1], aa[3 * j + 2]));
      const Mat3f& want = j == 0 ? model_R_root : expected[t].local_rotations[j];
      // %g keeps 6 significant digits.
      EXPECT_LT((R - want).cwiseAbs().maxCoeff(), 2e-5) << "record " << t << " joint " << j;
    }
    const Vec3f d = p_model - origin;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(tr[k], d[k], 1e-5 + 1e-5 * std::abs(d[k])) << "record " << t;
  }
}

}  // namespace
}  // namespace robustcap::live
