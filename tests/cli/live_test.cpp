// End-to-end on loopback: `robustcap simulate` streams a CMU clip to `robustcap serve`; the poses
// received over WebSocket and over VMC (an OSC parser written here, independent of the server's
// encoder) match `robustcap run` on the same sensors, in order, none missing; the recording
// replays bit-exactly; `--origin camera` sends byte for byte what the server sent before the output
// frame (tests/data/live/legacy_output). Every wait is bounded.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "robustcap/io/npy.h"

#include "cli_runner.h"
#include "serve_process.h"
#include "loopback.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kWeights = kData / "reference" / "w64" / "weights.pt";
const fs::path kClip = kData / "live" / "cmu_02_01_2s.bvh";
constexpr int kFrames = 120;  // the 2-s clip at 60 Hz
constexpr int kBones = 22;    // humanoid bones the body drives
using Clock = std::chrono::steady_clock;
using testing::CliResult;
using testing::port_after;
using testing::run_cli;
using testing::ServeProcess;
using testing::TestDir;
using testing::UdpSink;
using testing::WsClient;

// ---- an OSC parser (OSC 1.0: big-endian, 4-byte padded strings) ----
struct OscMessage {
  std::string address;
  std::string name;          // first string argument
  std::vector<float> floats;
};
std::uint32_t be32(const std::uint8_t* p) { return (std::uint32_t(p[0]) << 24) | (p[1] << 16) | (p[2] << 8) | p[3]; }
bool osc_string(const std::uint8_t* data, std::size_t size, std::size_t& pos, std::string& out) {
  const std::size_t start = pos;
  while (pos < size && data[pos] != 0) ++pos;
  if (pos >= size) return false;
  out.assign(reinterpret_cast<const char*>(data + start), pos - start);
  pos = (pos + 4) & ~std::size_t{3};
  return pos <= size;
}
bool parse_osc_message(const std::uint8_t* data, std::size_t size, OscMessage& m) {
  std::size_t pos = 0;
  std::string tags;
  if (!osc_string(data, size, pos, m.address) || !osc_string(data, size, pos, tags) || tags.empty() || tags[0] != ',')
    return false;
  for (char t : tags.substr(1)) {
    if (t == 's') {
      std::string s;
      if (!osc_string(data, size, pos, s)) return false;
      if (m.name.empty()) m.name = s;
    } else if (t == 'f' || t == 'i') {
      if (pos + 4 > size) return false;
      const std::uint32_t u = be32(data + pos);
      float f;
      if (t == 'f') std::memcpy(&f, &u, 4);
      else f = static_cast<float>(static_cast<std::int32_t>(u));
      m.floats.push_back(f);
      pos += 4;
    } else {
      return false;
    }
  }
  return pos == size;
}
bool parse_osc_bundle(const std::uint8_t* data, std::size_t size, std::vector<OscMessage>& out) {
  if (size < 16 || std::memcmp(data, "#bundle\0", 8) != 0) return false;
  std::size_t pos = 16;
  while (pos < size) {
    if (pos + 4 > size) return false;
    const std::uint32_t n = be32(data + pos);
    pos += 4;
    if (n % 4 || pos + n > size) return false;
    OscMessage m;
    if (!parse_osc_message(data + pos, n, m)) return false;
    out.push_back(std::move(m));
    pos += n;
  }
  return true;
}

class LiveCli : public ::testing::Test {
 protected:
  TestDir dir_{"robustcap_cli_live"};
  ServeProcess server_;  // declared after dir_: killed before dir_ is removed
};

TEST_F(LiveCli, SimulatedRigToServerMatchesRunOverWebSocketAndVmc) {
  // The VMC receiver: our own socket, before the server starts sending.
  const int vmc_fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(vmc_fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  socklen_t len = sizeof a;
  ::getsockname(vmc_fd, reinterpret_cast<sockaddr*>(&a), &len);
  const int big = 8 << 20;
  ::setsockopt(vmc_fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  const std::string vmc_target = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));

  const fs::path rec = dir_ / "session.rec";
  const std::string line = server_.start(dir_, {"--weights", kWeights.string(), "--udp-port", "0", "--http-port", "0",
                                                "--unity-port", "-1", "--vmc", vmc_target, "--record", rec.string(),
                                                "--origin", "camera", "-q"});
  ASSERT_FALSE(line.empty()) << server_.errors();
  const int udp_port = port_after(line, "udp 127.0.0.1:");
  const int http_port = port_after(line, "http://127.0.0.1:");
  ASSERT_GT(udp_port, 0) << line;
  ASSERT_GT(http_port, 0) << line;

  WsClient ws;
  ASSERT_TRUE(ws.connect(http_port, "/ws/viewer"));
  std::vector<nlohmann::json> ws_poses;
  std::thread ws_reader([&] {
    std::string msg;
    while (static_cast<int>(ws_poses.size()) < kFrames && ws.next_text(msg, 15000)) ws_poses.push_back(nlohmann::json::parse(msg));
  });
  std::vector<std::vector<OscMessage>> bundles;
  int bad_bundles = 0;
  std::thread vmc_reader([&] {
    std::vector<std::uint8_t> buf(65536);
    const auto deadline = Clock::now() + std::chrono::seconds(30);
    while (static_cast<int>(bundles.size()) < kFrames && Clock::now() < deadline) {
      pollfd pf{vmc_fd, POLLIN, 0};
      if (::poll(&pf, 1, 200) <= 0) continue;
      const ssize_t n = ::recv(vmc_fd, buf.data(), buf.size(), 0);
      std::vector<OscMessage> msgs;
      if (n > 0 && parse_osc_bundle(buf.data(), static_cast<std::size_t>(n), msgs)) bundles.push_back(std::move(msgs));
      else ++bad_bundles;
    }
  });
  const fs::path sensors = dir_ / "streamed.npz";
  const CliResult sim = run_cli("simulate " + kClip.string() + " --to 127.0.0.1:" + std::to_string(udp_port) +
                                " --fast --write-sensors " + sensors.string());
  ws_reader.join();
  vmc_reader.join();
  ::close(vmc_fd);
  ASSERT_EQ(sim.exit_code, 0) << sim.output;
  EXPECT_EQ(server_.stop(), 0);

  const CliResult run_result = run_cli("run " + sensors.string() + " --weights " + kWeights.string() + " --live -o " +
                                       (dir_ / "run.npz").string());
  ASSERT_EQ(run_result.exit_code, 0) << run_result.output;
  const io::NpzFile run = io::read_npz(dir_ / "run.npz");
  const std::vector<float> pose = run.at("pose").to_f32(), tran = run.at("tran").to_f32();
  ASSERT_EQ(pose.size(), static_cast<std::size_t>(kFrames) * 24 * 9);

  // WebSocket: every frame, in order, equal to run within 1e-5.
  ASSERT_EQ(static_cast<int>(ws_poses.size()), kFrames);
  for (int t = 0; t < kFrames; ++t) {
    const auto& m = ws_poses[t];
    ASSERT_EQ(m["frame"].get<int>(), t);
    ASSERT_EQ(m["seq"].get<int>(), t);
    const auto rot = m["rotations"].get<std::vector<float>>();
    ASSERT_EQ(rot.size(), 216u);
    for (int k = 0; k < 216; ++k) ASSERT_NEAR(rot[k], pose[t * 216 + k], 1e-5) << "frame " << t << " entry " << k;
    const auto p = m["p_camera_root"].get<std::vector<float>>();
    for (int d = 0; d < 3; ++d) ASSERT_NEAR(p[d], tran[t * 3 + d], 1e-5) << "frame " << t;
  }

  // VMC: every bone every frame; Root/Pos and each bone's rotation equal run's, after undoing the
  // documented frame change (model frame = camera_R_model^T camera frame, Unity = X mirrored).
  EXPECT_EQ(bad_bundles, 0);
  ASSERT_EQ(static_cast<int>(bundles.size()), kFrames);
  const auto Rcm_v = ws_poses[0]["camera_R_model"].get<std::vector<float>>();
  Eigen::Matrix3f Rcm;
  for (int k = 0; k < 9; ++k) Rcm(k / 3, k % 3) = Rcm_v[k];
  const Eigen::Matrix3f mirror = Eigen::Vector3f(-1, 1, 1).asDiagonal();
  const std::map<std::string, int> bone_joint = {
      {"Hips", 0}, {"LeftUpperLeg", 1}, {"RightUpperLeg", 2}, {"Spine", 3}, {"LeftLowerLeg", 4}, {"RightLowerLeg", 5},
      {"Chest", 6}, {"LeftFoot", 7}, {"RightFoot", 8}, {"UpperChest", 9}, {"LeftToes", 10}, {"RightToes", 11},
      {"Neck", 12}, {"LeftShoulder", 13}, {"RightShoulder", 14}, {"Head", 15}, {"LeftUpperArm", 16},
      {"RightUpperArm", 17}, {"LeftLowerArm", 18}, {"RightLowerArm", 19}, {"LeftHand", 20}, {"RightHand", 21}};
  const auto run_rotation = [&](int t, int j) {
    Eigen::Matrix3f R;
    for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = pose[t * 216 + j * 9 + k];
    return R;
  };
  const auto vmc_rotation = [&](const OscMessage& m) {
    // VMC (x, y, z, w) in Unity's frame -> the right-handed rotation: conjugate by the X mirror.
    const Eigen::Quaternionf q(m.floats[6], m.floats[3], m.floats[4], m.floats[5]);
    return Eigen::Matrix3f(mirror * q.normalized().toRotationMatrix() * mirror);
  };
  for (int t = 0; t < kFrames; ++t) {
    std::map<std::string, const OscMessage*> bones;
    const OscMessage* root = nullptr;
    bool ok_seen = false, time_seen = false;
    for (const auto& m : bundles[t]) {
      if (m.address == "/VMC/Ext/Bone/Pos" && m.floats.size() == 7) bones[m.name] = &m;
      if (m.address == "/VMC/Ext/Root/Pos" && m.floats.size() == 7) root = &m;
      ok_seen = ok_seen || (m.address == "/VMC/Ext/OK" && m.floats.size() == 1 && m.floats[0] == 1);
      time_seen = time_seen || m.address == "/VMC/Ext/T";
    }
    ASSERT_TRUE(ok_seen && time_seen) << "frame " << t;
    ASSERT_EQ(static_cast<int>(bones.size()), kBones) << "frame " << t;
    ASSERT_NE(root, nullptr) << "frame " << t;
    const Eigen::Vector3f p_model = Rcm.transpose() * Eigen::Vector3f(tran[t * 3], tran[t * 3 + 1], tran[t * 3 + 2]);
    EXPECT_NEAR(root->floats[0], -p_model.x(), 1e-5);
    EXPECT_NEAR(root->floats[1], p_model.y(), 1e-5);
    EXPECT_NEAR(root->floats[2], p_model.z(), 1e-5);
    EXPECT_LT((vmc_rotation(*root) - Rcm.transpose() * run_rotation(t, 0)).cwiseAbs().maxCoeff(), 1e-5) << "frame " << t;
    for (const auto& [name, joint] : bone_joint) {
      ASSERT_TRUE(bones.count(name)) << name;
      const Eigen::Matrix3f expected = joint == 0 ? Eigen::Matrix3f::Identity() : run_rotation(t, joint);
      EXPECT_LT((vmc_rotation(*bones[name]) - expected).cwiseAbs().maxCoeff(), 1e-5) << "frame " << t << " " << name;
    }
  }

  // The recording replays bit-exactly.
  const CliResult replay = run_cli("replay " + rec.string() + " --weights " + kWeights.string());
  EXPECT_EQ(replay.exit_code, 0) << replay.output;
  EXPECT_NE(replay.output.find("120 recorded poses, 120 replayed: bit-exact"), std::string::npos) << replay.output;
}

// The message with its t_ns value (the sender's wall clock) blanked.
std::string without_clock(const std::string& json) {
  const std::string key = "\"t_ns\":";
  const auto at = json.find(key);
  if (at == std::string::npos) return json;
  const auto end = json.find(',', at);
  return json.substr(0, at + key.size()) + "T" + json.substr(end);
}

TEST_F(LiveCli, OriginCameraReproducesTheOutputBeforeTheOutputFrame) {
  constexpr std::size_t kGoldenFrames = 30;
  const fs::path golden = kData / "live" / "legacy_output";
  std::vector<std::string> want_vmc;
  {
    std::ifstream in(golden / "vmc_seed3_30.bin", std::ios::binary);
    std::uint8_t n4[4];
    while (in.read(reinterpret_cast<char*>(n4), 4)) {
      const std::uint32_t n = n4[0] | (n4[1] << 8) | (n4[2] << 16) | (std::uint32_t(n4[3]) << 24);
      std::string d(n, '\0');
      in.read(d.data(), n);
      want_vmc.push_back(std::move(d));
    }
  }
  std::vector<std::string> want_json;
  {
    std::ifstream in(golden / "viewer_seed3_30.jsonl");
    for (std::string l; std::getline(in, l);) want_json.push_back(without_clock(l));
  }
  ASSERT_EQ(want_vmc.size(), kGoldenFrames);
  ASSERT_EQ(want_json.size(), kGoldenFrames);

  UdpSink vmc;
  const std::string line = server_.start(dir_, {"--weights", kWeights.string(), "--udp-port", "0", "--http-port", "0",
                                                "--unity-port", "-1", "--vmc", "127.0.0.1:" + std::to_string(vmc.port()),
                                                "--origin", "camera", "-q"});
  ASSERT_FALSE(line.empty()) << server_.errors();
  const int udp_port = port_after(line, "udp 127.0.0.1:");
  const int http_port = port_after(line, "http://127.0.0.1:");
  WsClient ws;
  ASSERT_TRUE(ws.connect(http_port, "/ws/viewer"));
  std::vector<std::string> got_json;
  std::thread ws_reader([&] {
    std::string msg;
    while (got_json.size() < kGoldenFrames && ws.next_text(msg, 15000)) got_json.push_back(without_clock(msg));
  });
  const CliResult sim = run_cli("simulate " + kClip.string() + " --to 127.0.0.1:" + std::to_string(udp_port) +
                                " --fast --seed 3 --max-frames 30 -q");
  ASSERT_EQ(sim.exit_code, 0) << sim.output;
  const std::vector<std::string> got_vmc = vmc.receive(kGoldenFrames, 5000);
  ws_reader.join();
  EXPECT_EQ(server_.stop(), 0);
  ASSERT_EQ(got_vmc.size(), kGoldenFrames);
  ASSERT_EQ(got_json.size(), kGoldenFrames);
  for (std::size_t t = 0; t < kGoldenFrames; ++t) {
    EXPECT_TRUE(got_vmc[t] == want_vmc[t]) << "VMC datagram " << t << " differs from the legacy output";
    EXPECT_EQ(got_json[t], want_json[t]) << "viewer message " << t;
  }
}

TEST_F(LiveCli, BadOptionsAreOneLineErrors) {
  const CliResult vmc = run_cli("serve --weights " + kWeights.string() + " --vmc nohost --duration-s 1");
  EXPECT_EQ(vmc.exit_code, 2);
  EXPECT_NE(vmc.output.find("--vmc: expected HOST:PORT"), std::string::npos);
  EXPECT_EQ(run_cli("simulate " + kClip.string() + " --to 127.0.0.1:0").exit_code, 2);
  const CliResult dropout = run_cli("simulate " + kClip.string() + " --to 127.0.0.1:9 --dropout 9:1-2");
  EXPECT_EQ(dropout.exit_code, 2);
  EXPECT_NE(dropout.output.find("--dropout '9:1-2'"), std::string::npos);
  EXPECT_EQ(run_cli("simulate " + kClip.string() + " --to 127.0.0.1:9 --format xml").exit_code, 2);
  std::ofstream(dir_ / "bad.rec") << "not a recording";
  const CliResult replay = run_cli("replay " + (dir_ / "bad.rec").string() + " --weights " + kWeights.string());
  EXPECT_EQ(replay.exit_code, 2);
  EXPECT_NE(replay.output.find("expected a robustcap recording"), std::string::npos);
  const CliResult scale = run_cli("serve --weights " + kWeights.string() + " --vmc-scale 0 --duration-s 1");
  EXPECT_EQ(scale.exit_code, 2);
  EXPECT_NE(scale.output.find("--vmc-scale"), std::string::npos) << scale.output;
  const CliResult offset = run_cli("serve --weights " + kWeights.string() + " --vmc-offset 1,2 --duration-s 1");
  EXPECT_EQ(offset.exit_code, 2);
  EXPECT_NE(offset.output.find("--vmc-offset"), std::string::npos) << offset.output;
  const CliResult origin = run_cli("serve --weights " + kWeights.string() + " --origin floor --duration-s 1");
  EXPECT_EQ(origin.exit_code, 2);
  EXPECT_NE(origin.output.find("--origin"), std::string::npos) << origin.output;
  for (const char* cmd : {"serve", "simulate", "replay"}) {
    const CliResult help = run_cli(std::string(cmd) + " --help");
    EXPECT_EQ(help.exit_code, 0);
    EXPECT_NE(help.output.find("--"), std::string::npos);
  }
}

}  // namespace
}  // namespace robustcap
