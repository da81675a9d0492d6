// VMC as a real receiver sees it: `robustcap serve --vmc` (the output frame, --origin start) sends a
// simulated CMU walk to liblo's `oscdump` (Debian's liblo-tools), which parses every bundle. From
// the dumped messages alone (Unity's left-handed frame, Root/Pos plus the bones' local positions and
// rotations) the test rebuilds the avatar and checks what a VMC receiver shows: the root starts
// within 1 cm of the origin horizontally, the lowest sole (heel and toe sites of docs/body-sites.md
// on the rebuilt bones) stays within 3 cm of y = 0 on every frame, the heading at the start is +Z
// with --face-forward and the subject's true heading seen from the camera without it, /VMC/Ext/T
// follows the readings' timestamps, and --vmc-scale scales the avatar about the floor. The
// WebSocket viewer gets the same root in the same frame. Skipped when oscdump is missing.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/body/body_model.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/io/npy.h"
#include "robustcap/live/vmc.h"

#include "cli_runner.h"
#include "serve_process.h"
#include "loopback.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

using math::Mat3f;
using math::Vec3f;
using testing::CliResult;
using testing::port_after;
using testing::run_cli;
using testing::run_command;
using testing::ServeProcess;
using testing::TestDir;
using testing::WsClient;

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kModel = fs::path(ROBUSTCAP_SOURCE_DIR) / "models" / "default.safetensors";
const fs::path kClip = kData / "live" / "cmu_02_01_2s.bvh";
constexpr int kFrames = 120;

bool have_oscdump() { return run_command("command -v oscdump > /dev/null 2>&1").exit_code == 0; }

// A free UDP port on loopback (bound, read, released: oscdump binds it next).
int free_udp_port() { return testing::UdpSink().port(); }

// One bundle as oscdump printed it: "TIMETAG /VMC/Ext/Bone/Pos sfffffff "Hips" x y z qx qy qz qw".
struct Bundle {
  float time_s = -1;
  bool ok = false;
  std::vector<float> root;                            // 7 values
  std::map<std::string, std::vector<float>> bones;    // 7 values each
};

// Bundles in order; `bad` counts lines that are not the messages the server sends.
std::vector<Bundle> parse_oscdump(const std::string& text, int& bad) {
  std::vector<Bundle> bundles;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    std::istringstream f(line);
    std::string tag, address, types;
    f >> tag >> address >> types;
    if (address == "/VMC/Ext/OK") {
      int v = 0;
      f >> v;
      bundles.emplace_back();
      bundles.back().ok = v == 1 && types == "i";
      continue;
    }
    if (bundles.empty()) {
      ++bad;
      continue;
    }
    Bundle& b = bundles.back();
    if (address == "/VMC/Ext/T" && types == "f") {
      f >> b.time_s;
    } else if ((address == "/VMC/Ext/Root/Pos" || address == "/VMC/Ext/Bone/Pos") && types == "sfffffff") {
      std::string name;
      f >> name;
      std::vector<float> v(7);
      for (float& x : v) f >> x;
      if (!f || name.size() < 3) {
        ++bad;
        continue;
      }
      name = name.substr(1, name.size() - 2);  // the quotes oscdump adds
      (address == "/VMC/Ext/Root/Pos" ? b.root : b.bones[name]) = v;
    } else {
      ++bad;
    }
  }
  return bundles;
}

// Unity (left-handed, X mirrored) back to the right-handed frame.
Vec3f unmirror(float x, float y, float z) { return Vec3f(-x, y, z); }
Mat3f unmirror_rotation(const std::vector<float>& v) {  // v[3..6] = qx, qy, qz, qw
  const Eigen::Quaternionf q(v[6], v[3], v[4], v[5]);
  const Mat3f mirror = Vec3f(-1, 1, 1).asDiagonal();
  return mirror * q.normalized().toRotationMatrix() * mirror;
}

// The avatar a receiver builds from one bundle: every bone's world rotation and position from the
// received local ones (Root -> Hips -> ... in the body's hierarchy), in the right-handed frame.
struct Avatar {
  std::array<Mat3f, body::kNumJoints> global;
  std::array<Vec3f, body::kNumJoints> joints;
};
bool rebuild(const Bundle& b, const body::BodyModel& body, Avatar& a, float scale = 1.0f) {
  if (b.root.size() != 7) return false;
  const Mat3f root_R = unmirror_rotation(b.root);
  const Vec3f root_p = unmirror(b.root[0], b.root[1], b.root[2]);
  for (int j = 0; j < body::kNumJoints; ++j) {
    a.global[j] = Mat3f::Identity();
    a.joints[j] = Vec3f::Zero();
  }
  for (const live::VmcBone& bone : live::kVmcBones) {
    const auto it = b.bones.find(std::string(bone.name));
    if (it == b.bones.end()) return false;
    const std::vector<float>& v = it->second;
    const int j = body::index(bone.joint);
    const int parent = body::kParents[j];
    const Mat3f& parent_R = parent < 0 ? root_R : a.global[parent];
    const Vec3f& parent_p = parent < 0 ? root_p : a.joints[parent];
    a.global[j] = parent_R * unmirror_rotation(v);
    a.joints[j] = parent_p + parent_R * unmirror(v[0], v[1], v[2]);
  }
  // The hand joints (22, 23) carry no VMC bone: they follow the wrists at the body's offsets (scaled
  // as the avatar).
  for (int j : {22, 23}) {
    const int parent = body::kParents[j];
    a.global[j] = a.global[parent];
    a.joints[j] = a.joints[parent] + a.global[parent] * (scale * body.bones()[j]);
  }
  return true;
}
float lowest_sole(const Avatar& a, const body::BodyModel& body, float scale) {
  float lowest = 1e9f;
  for (int landmark : body::kSoleLandmarks) {
    body::Site site = body.landmark_sites()[static_cast<std::size_t>(landmark)];
    site.rest_offset *= scale;  // the sites scale with the avatar
    lowest = std::min(lowest, body::site_position(body, site, a.global, a.joints).y());
  }
  for (const Vec3f& p : a.joints) lowest = std::min(lowest, p.y());
  return lowest;
}
// Heading of a root orientation: the angle of its forward axis (+Z) from +Z towards +X, radians.
float heading(const Mat3f& world_R_root) { return std::atan2(world_R_root(0, 2), world_R_root(2, 2)); }
float wrap(float a) { return std::remainder(a, 2.0f * static_cast<float>(M_PI)); }

class VmcReceiver : public ::testing::TestWithParam<bool> {
 protected:
  TestDir dir_{"robustcap_vmc_receiver"};
  ServeProcess server_;  // declared after dir_: killed before dir_ is removed
};

struct Take {
  std::vector<Bundle> bundles;
  std::vector<nlohmann::json> viewer;
  int bad_lines = 0;
  std::string serve_summary;
};

// serve (extra args) -> oscdump, the simulated walk streamed in real time; the viewer listens too.
Take capture(ServeProcess& server, const TestDir& dir, const std::vector<std::string>& extra, const fs::path& sensors) {
  Take take;
  static int takes = 0;  // each take in its own folder: ServeProcess reads the server's first line from there
  const fs::path folder = dir / ("take" + std::to_string(++takes));
  fs::create_directories(folder);
  const int port = free_udp_port();
  const fs::path dump = folder / "oscdump.txt";
  // oscdump in the background, line-buffered into a file; its pid to stop it afterwards.
  const CliResult started = run_command("oscdump -L " + std::to_string(port) + " > " + dump.string() +
                                        " 2>&1 & echo $!");
  const int oscdump_pid = std::atoi(started.output.c_str());
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  std::vector<std::string> args = {"--weights", kModel.string(), "--udp-port", "0", "--http-port", "0", "--unity-port",
                                   "-1", "--vmc", "127.0.0.1:" + std::to_string(port), "-q"};
  args.insert(args.end(), extra.begin(), extra.end());
  const std::string line = server.start(folder, args);
  EXPECT_FALSE(line.empty()) << server.errors();
  const int udp_port = port_after(line, "udp 127.0.0.1:");
  WsClient ws;
  EXPECT_TRUE(ws.connect(port_after(line, "http://127.0.0.1:"), "/ws/viewer"));
  std::thread reader([&] {
    std::string msg;
    while (static_cast<int>(take.viewer.size()) < kFrames && ws.next_text(msg, 15000))
      take.viewer.push_back(nlohmann::json::parse(msg));
  });
  const CliResult sim = run_cli("simulate " + kClip.string() + " --to 127.0.0.1:" + std::to_string(udp_port) +
                                " --seed 4 -q --write-sensors " + sensors.string());
  EXPECT_EQ(sim.exit_code, 0) << sim.output;
  reader.join();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // oscdump writes the last bundle
  EXPECT_EQ(server.stop(), 0);
  if (oscdump_pid > 0) ::kill(oscdump_pid, SIGTERM);
  take.bundles = parse_oscdump(testing::slurp(dump), take.bad_lines);
  return take;
}

TEST_P(VmcReceiver, OscdumpParsesEveryBundleAndTheAvatarStandsOnTheFloorAtTheOrigin) {
  if (!have_oscdump()) GTEST_SKIP() << "needs oscdump (Debian's liblo-tools; scripts/setup.sh installs it)";
  const bool face_forward = GetParam();
  const body::BodyModel body = body::BodyModel::default_body();
  const fs::path sensors = dir_ / "sensors.npz";
  std::vector<std::string> extra;
  if (face_forward) extra.push_back("--face-forward");
  const Take take = capture(server_, dir_, extra, sensors);

  // A real receiver parsed every bundle: one per pose, each complete.
  EXPECT_EQ(take.bad_lines, 0);
  ASSERT_EQ(static_cast<int>(take.bundles.size()), kFrames);
  ASSERT_EQ(static_cast<int>(take.viewer.size()), kFrames);
  std::vector<Avatar> avatars(kFrames);
  float worst_sole = 0, lowest = 1e9f, highest = -1e9f;
  for (int t = 0; t < kFrames; ++t) {
    const Bundle& b = take.bundles[static_cast<std::size_t>(t)];
    ASSERT_TRUE(b.ok) << "bundle " << t;
    ASSERT_EQ(b.bones.size(), live::kVmcBones.size()) << "bundle " << t;
    ASSERT_TRUE(rebuild(b, body, avatars[t])) << "bundle " << t;
    // /VMC/Ext/T: the simulated readings are stamped at 60 Hz from the first one.
    EXPECT_NEAR(b.time_s, t / 60.0f, 1e-4) << "bundle " << t;
    const float sole = lowest_sole(avatars[t], body, 1.0f);
    worst_sole = std::max(worst_sole, std::abs(sole));
    lowest = std::min(lowest, sole);
    highest = std::max(highest, sole);
    // The viewer: the same root, in the same frame (VMC's X mirrored back; oscdump prints 6 decimals).
    const auto p = take.viewer[t]["p_world_root"].get<std::vector<float>>();
    ASSERT_EQ(take.viewer[t]["origin"], "start");
    for (int d = 0; d < 3; ++d) EXPECT_NEAR(p[d], avatars[t].joints[0][d], 2e-6) << "frame " << t;
  }
  std::printf("lowest sole over the walk: %.4f .. %.4f m; first root (%.5f, %.5f) m; heading %.2f deg\n", lowest,
              highest, avatars[0].joints[0].x(), avatars[0].joints[0].z(),
              heading(avatars[0].global[0]) * 180.0f / static_cast<float>(M_PI));
  EXPECT_LT(std::hypot(avatars[0].joints[0].x(), avatars[0].joints[0].z()), 0.01f) << "the root starts at the origin";
  EXPECT_LT(worst_sole, 0.03f) << "the lowest sole stays within 3 cm of the floor";

  // The heading at the start: +Z with --face-forward; otherwise the subject's true heading seen from
  // the camera, in the gravity-aligned frame (the estimator's first frame is within 15 degrees).
  if (face_forward) {
    EXPECT_NEAR(heading(avatars[0].global[0]), 0.0f, 2e-3f);
  } else {
    const io::NpzFile s = io::read_npz(sensors);
    const std::vector<float> gt = s.at("gt_pose").to_f32(), g = s.at("gravity").to_f32();
    Mat3f camera_R_root;
    for (int k = 0; k < 9; ++k) camera_R_root(k / 3, k % 3) = gt[k];
    const Mat3f world_R_root = eval::world_R_camera_gravity_aligned(Vec3f(g[0], g[1], g[2])) * camera_R_root;
    EXPECT_LT(std::abs(wrap(heading(avatars[0].global[0]) - heading(world_R_root))), 15.0f * M_PI / 180.0f);
  }
}

INSTANTIATE_TEST_SUITE_P(FaceForward, VmcReceiver, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "FaceForward" : "CameraHeading"; });

TEST(VmcReceiverScale, ScaleShrinksTheAvatarAboutTheFloorAndOffsetMovesItsRoot) {
  if (!have_oscdump()) GTEST_SKIP() << "needs oscdump (Debian's liblo-tools; scripts/setup.sh installs it)";
  TestDir dir{"robustcap_vmc_scale"};
  const body::BodyModel body = body::BodyModel::default_body();
  ServeProcess plain_server, scaled_server;
  const Take plain = capture(plain_server, dir, {}, dir / "a.npz");
  const Take scaled = capture(scaled_server, dir, {"--vmc-scale", "0.8", "--vmc-offset", "1,0,-2"}, dir / "b.npz");
  ASSERT_EQ(static_cast<int>(plain.bundles.size()), kFrames);
  ASSERT_EQ(static_cast<int>(scaled.bundles.size()), kFrames);
  for (int t = 0; t < kFrames; t += 10) {
    Avatar a, b;
    ASSERT_TRUE(rebuild(plain.bundles[t], body, a));
    ASSERT_TRUE(rebuild(scaled.bundles[t], body, b, 0.8f));
    // Unity's offset (1, 0, -2) is (-1, 0, -2) in the right-handed frame.
    const Vec3f offset(-1.0f, 0.0f, -2.0f);
    for (int j = 0; j < body::kNumJoints; ++j)
      EXPECT_LT((b.joints[j] - (0.8f * a.joints[j] + offset)).norm(), 1e-4f) << "frame " << t << " joint " << j;
    EXPECT_NEAR(lowest_sole(b, body, 0.8f), 0.8f * lowest_sole(a, body, 1.0f), 1e-4f) << "frame " << t;
  }
}

}  // namespace
}  // namespace robustcap
