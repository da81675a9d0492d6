// The live viewer page in headless Chromium: `robustcap serve` on loopback (free ports), the page
// opened from it, a CMU clip streamed by `robustcap simulate` in real time; tests/web/viewer_check.mjs
// checks the page connects, receives poses, draws a moving body and shows the server's counters,
// with no console errors and nothing fetched from elsewhere. Screenshots are kept under the build
// dir (live-viewer/). Skipped when node, chromium or web/node_modules are missing.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kSource = ROBUSTCAP_SOURCE_DIR;
const fs::path kWeights = kData / "reference" / "w64" / "weights.pt";
const fs::path kClip = kData / "live" / "cmu_02_01_2s.bvh";

std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

int port_after(const std::string& text, const std::string& key) {
  const auto p = text.find(key);
  return p == std::string::npos ? -1 : std::atoi(text.c_str() + p + key.size());
}

bool have_browser() {
  return std::system("command -v node >/dev/null 2>&1") == 0 && fs::exists("/usr/bin/chromium") &&
         fs::exists(kSource / "web" / "node_modules" / "playwright-core");
}

class LiveViewer : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("robustcap_live_viewer_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (server_ > 0) {
      ::kill(server_, SIGKILL);
      ::waitpid(server_, nullptr, 0);
    }
    fs::remove_all(dir_);
  }
  // Starts `robustcap serve ARGS`; returns its first stdout line (the bound addresses).
  std::string start_server(const std::vector<std::string>& args) {
    const fs::path out = dir_ / "serve.out";
    server_ = ::fork();
    if (server_ == 0) {
      std::freopen(out.c_str(), "w", stdout);
      std::freopen((dir_ / "serve.err").c_str(), "w", stderr);
      std::vector<char*> argv{const_cast<char*>(ROBUSTCAP_CLI), const_cast<char*>("serve")};
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      ::execv(ROBUSTCAP_CLI, argv.data());
      ::_exit(127);
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string s = slurp(out);
      if (s.find('\n') != std::string::npos) return s;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return {};
  }
  fs::path dir_;
  pid_t server_ = -1;
};

TEST_F(LiveViewer, ConnectsReceivesPosesAndDrawsAMovingBody) {
  if (!have_browser()) GTEST_SKIP() << "needs node, /usr/bin/chromium and web/node_modules (scripts/setup.sh)";
  const std::string line = start_server({"--weights", kWeights.string(), "--udp-port", "0", "--http-port", "0",
                                         "--unity-port", "-1", "-q"});
  ASSERT_FALSE(line.empty()) << slurp(dir_ / "serve.err");
  const int udp_port = port_after(line, "udp 127.0.0.1:");
  const int http_port = port_after(line, "http://127.0.0.1:");
  ASSERT_GT(udp_port, 0) << line;
  ASSERT_GT(http_port, 0) << line;

  const fs::path shots = fs::path(ROBUSTCAP_CLI).parent_path() / "live-viewer";
  fs::create_directories(shots);
  for (const char* f : {"viewer_1.png", "viewer_2.png"}) fs::remove(shots / f);
  const std::string check = "node " + (kSource / "tests" / "web" / "viewer_check.mjs").string() + " http://127.0.0.1:" +
                            std::to_string(http_port) + "/ " + shots.string() + " 2>&1";
  FILE* node = ::popen(check.c_str(), "r");
  ASSERT_NE(node, nullptr);
  std::string node_out;
  char buf[4096];
  // Stream only once the page's WebSocket is open, so it sees the clip from its first frames.
  while (node_out.find("viewer connected") == std::string::npos && std::fgets(buf, sizeof buf, node)) node_out += buf;
  int sim = -1;
  if (node_out.find("viewer connected") != std::string::npos) {
    // Real time (60 Hz, 2 s): the page has time to take both snapshots while the body walks.
    const std::string cmd = std::string(ROBUSTCAP_CLI) + " simulate " + kClip.string() + " --to 127.0.0.1:" +
                            std::to_string(udp_port) + " -q >" + (dir_ / "sim.out").string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    sim = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  while (std::fgets(buf, sizeof buf, node)) node_out += buf;
  const int status = ::pclose(node);
  EXPECT_EQ(sim, 0) << slurp(dir_ / "sim.out");
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << node_out << slurp(dir_ / "serve.err");
  EXPECT_NE(node_out.find("viewer ok"), std::string::npos) << node_out;
  for (const char* f : {"viewer_1.png", "viewer_2.png"}) {
    ASSERT_TRUE(fs::exists(shots / f)) << f;
    EXPECT_GT(fs::file_size(shots / f), 10000u) << f;
  }
  std::printf("%s", node_out.c_str());
}

TEST_F(LiveViewer, CapturePageSendsMediaPipeKeypointsFromAVideoFile) {
  if (!have_browser() || !fs::exists(kSource / "web" / "node_modules" / "@mediapipe" / "pose" / "pose.js"))
    GTEST_SKIP() << "needs node, /usr/bin/chromium and web/node_modules with @mediapipe/pose (scripts/setup.sh)";
  const std::string line = start_server({"--weights", kWeights.string(), "--udp-port", "-1", "--http-port", "0",
                                         "--unity-port", "-1", "-q"});
  ASSERT_FALSE(line.empty()) << slurp(dir_ / "serve.err");
  const int http_port = port_after(line, "http://127.0.0.1:");
  ASSERT_GT(http_port, 0) << line;
  const fs::path shots = fs::path(ROBUSTCAP_CLI).parent_path() / "live-capture";
  fs::create_directories(shots);
  const std::string check = "node " + (kSource / "tests" / "web" / "capture_check.mjs").string() + " http://127.0.0.1:" +
                            std::to_string(http_port) + "/capture " + (kData / "live" / "capture_figure.webm").string() +
                            " " + shots.string() + " 2>&1";
  FILE* node = ::popen(check.c_str(), "r");
  ASSERT_NE(node, nullptr);
  std::string out;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, node)) out += buf;
  const int status = ::pclose(node);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out << slurp(dir_ / "serve.err");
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
  std::printf("%s", out.c_str());
}

}  // namespace
}  // namespace robustcap
