// The live viewer page in headless Chromium: `robustcap serve` on loopback (free ports), the page
// opened from it, a CMU clip streamed by `robustcap simulate` in real time; tests/web/viewer_check.mjs
// checks the page connects, receives poses, draws a moving body, shows the server's counters and
// records a take from its take panel (serve --record-dir),
// with no console errors and nothing fetched from elsewhere. Screenshots are kept under the build
// dir (live-viewer/). Skipped when node, chromium or web/node_modules are missing.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "cli_runner.h"
#include "robustcap/io/camera_intrinsics.h"
#include "serve_process.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kSource = ROBUSTCAP_SOURCE_DIR;
const fs::path kWeights = kData / "reference" / "w64" / "weights.pt";
const fs::path kClip = kData / "live" / "cmu_02_01_2s.bvh";

using testing::CliResult;
using testing::have_browser;
using testing::kNeedsBrowser;
using testing::port_after;
using testing::run_cli;
using testing::run_command;
using testing::ServeProcess;
using testing::TestDir;
using testing::web_check;

class LiveViewer : public ::testing::Test {
 protected:
  TestDir dir_{"robustcap_live_viewer"};
  ServeProcess server_;  // declared after dir_: killed before dir_ is removed
};

TEST_F(LiveViewer, ConnectsReceivesPosesAndDrawsAMovingBody) {
  if (!have_browser()) GTEST_SKIP() << kNeedsBrowser;
  const std::string line = server_.start(dir_, {"--weights", kWeights.string(), "--udp-port", "0", "--http-port", "0",
                                                "--unity-port", "-1", "--record-dir", (dir_ / "takes").string(), "-q"});
  ASSERT_FALSE(line.empty()) << server_.errors();
  const int udp_port = port_after(line, "udp 127.0.0.1:");
  const int http_port = port_after(line, "http://127.0.0.1:");
  ASSERT_GT(udp_port, 0) << line;
  ASSERT_GT(http_port, 0) << line;

  const fs::path shots = fs::path(ROBUSTCAP_CLI).parent_path() / "live-viewer";
  fs::create_directories(shots);
  for (const char* f : {"viewer_1.png", "viewer_2.png"}) fs::remove(shots / f);
  const std::string check = "node " + web_check("viewer_check.mjs").string() + " http://127.0.0.1:" +
                            std::to_string(http_port) + "/ " + shots.string() + " 2>&1";
  // Stream only once the page's WebSocket is open, so it sees the clip from its first frames; real
  // time (60 Hz, 2 s), so the page has time to take both snapshots while the body walks; again once
  // the page has started a take from its panel.
  int streamed = 0;
  CliResult sim, sim_take;
  const std::string simulate = "simulate " + kClip.string() + " --to 127.0.0.1:" + std::to_string(udp_port) + " -q";
  const CliResult node = run_command(check, [&](const std::string& line) {
    if (streamed == 0 && line.find("viewer connected") != std::string::npos) {
      streamed = 1;
      sim = run_cli(simulate);
    } else if (streamed == 1 && line.find("viewer take started") != std::string::npos) {
      streamed = 2;
      sim_take = run_cli(simulate);
    }
  });
  EXPECT_EQ(sim.exit_code, 0) << sim.output;
  EXPECT_EQ(streamed, 2) << "the page started no take";
  EXPECT_EQ(sim_take.exit_code, 0) << sim_take.output;
  ASSERT_EQ(node.exit_code, 0) << node.output << server_.errors();
  EXPECT_NE(node.output.find("viewer ok"), std::string::npos) << node.output;
  for (const char* f : {"viewer_1.png", "viewer_2.png"}) {
    ASSERT_TRUE(fs::exists(shots / f)) << f;
    EXPECT_GT(fs::file_size(shots / f), 10000u) << f;
  }
  EXPECT_TRUE(fs::exists(dir_ / "takes" / "viewer_take.rec")) << "the take the page recorded";
  std::printf("%s", node.output.c_str());
}

TEST_F(LiveViewer, CapturePageSendsMediaPipeKeypointsFromAVideoFile) {
  if (!have_browser() || !fs::exists(kSource / "web" / "node_modules" / "@mediapipe" / "pose" / "pose.js"))
    GTEST_SKIP() << "needs node, /usr/bin/chromium and web/node_modules with @mediapipe/pose (scripts/setup.sh)";
  // A calibrated camera (what `camera calibrate` writes) at twice the video's 480 x 360: the page
  // must send its K scaled to the video, not the field-of-view guess.
  io::CameraIntrinsics camera;
  camera.K << 1100.0, 0.0, 470.0, 0.0, 1090.0, 362.0, 0.0, 0.0, 1.0;
  camera.width_px = 960;
  camera.height_px = 720;
  camera.reprojection_rms_px = 0.25;
  camera.views = 20;
  io::write_camera_intrinsics(dir_ / "camera.json", camera);
  const std::string line = server_.start(dir_, {"--weights", kWeights.string(), "--udp-port", "-1", "--http-port", "0",
                                                "--unity-port", "-1", "--camera", (dir_ / "camera.json").string(), "-q"});
  ASSERT_FALSE(line.empty()) << server_.errors();
  const int http_port = port_after(line, "http://127.0.0.1:");
  ASSERT_GT(http_port, 0) << line;
  const fs::path shots = fs::path(ROBUSTCAP_CLI).parent_path() / "live-capture";
  fs::create_directories(shots);
  const std::string check = "node " + web_check("capture_check.mjs").string() + " http://127.0.0.1:" +
                            std::to_string(http_port) + "/capture " + (kData / "live" / "capture_figure.webm").string() +
                            " " + shots.string() + " 2>&1";
  const CliResult node = run_command(check);
  const std::string& out = node.output;
  ASSERT_EQ(node.exit_code, 0) << out << server_.errors();
  const auto brace = out.find('{');
  ASSERT_NE(brace, std::string::npos) << out;
  const nlohmann::json r = nlohmann::json::parse(out.substr(brace, out.find('\n', brace) - brace));
  // 2 s of video at 10 processed frames per second; every frame becomes one packet.
  EXPECT_GE(r["frames"].get<int>(), 19) << out;
  EXPECT_EQ(r["sent"].get<int>(), r["frames"].get<int>()) << out;
  // The server parsed and accepted every one (JSON, "space":"normalized" with K and image_size).
  EXPECT_EQ(r["stats"]["received"].get<int>(), r["sent"].get<int>()) << out;
  EXPECT_EQ(r["stats"]["accepted"].get<int>(), r["sent"].get<int>()) << out;
  EXPECT_EQ(r["stats"]["dropped"]["malformed"].get<int>() + r["stats"]["dropped"]["invalid"].get<int>(), 0) << out;
  // The figure in the fixture is drawn to be detectable: MediaPipe finds it with visible landmarks.
  EXPECT_GT(r["detected"].get<int>(), 0) << out;
  EXPECT_GT(r["visibility"].get<double>(), 0.3) << out;
  // Every MediaPipe file came from the server (capture_check fails on any other origin).
  EXPECT_FALSE(r["mediapipe_files"].empty()) << out;
  // The packets carried the calibrated K at the video's size (half of 960 x 720).
  ASSERT_TRUE(r["K"].is_array()) << out;
  EXPECT_DOUBLE_EQ(r["K"][0][0].get<double>(), 550.0) << out;
  EXPECT_DOUBLE_EQ(r["K"][1][1].get<double>(), 545.0) << out;
  EXPECT_DOUBLE_EQ(r["K"][0][2].get<double>(), 235.0) << out;
  EXPECT_DOUBLE_EQ(r["K"][1][2].get<double>(), 181.0) << out;
  EXPECT_NE(r["K_source"].get<std::string>().find("calibrated camera (960 × 720"), std::string::npos) << out;
  std::printf("%s", out.c_str());
}

}  // namespace
}  // namespace robustcap
