// The server's guided calibration over HTTP (/calibration): POST starts the flow, raw inertial
// packets of a rig with known mounting offsets are fed through the server's packet path, GET
// follows the phases to "done" with per-IMU residuals; the calibration is then installed (inertial
// packets give poses) and saved. Bad requests and a calibration during a recording are refused.
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <random>
#include <set>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "live/loopback_http.h"
#include "live/synthetic_imu_rig.h"
#include "robustcap/base/error.h"
#include "robustcap/live/packets.h"
#include "robustcap/live/server.h"

namespace robustcap::live {
namespace {

using ::testing::HasSubstr;
using testing::angle_deg;
using testing::Rig;
namespace fs = std::filesystem;

const fusion::MethodWeights& weights() {
  static const fusion::MethodWeights w =
      fusion::MethodWeights::load(fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt");
  return w;
}
const body::BodyModel& model() {
  static const body::BodyModel b = body::BodyModel::default_body();
  return b;
}

using testing::HttpReply;
// GET or POST /calibration.
HttpReply http(int port, const std::string& method, const std::string& body = "") {
  return testing::http(port, method, "/calibration", body);
}

std::vector<std::uint8_t> inertial_packet(const RawImuFrame& frame, std::uint32_t seq) {
  Packet p;
  p.type = PacketType::kImu;
  p.sequence = seq;
  p.imu.kind = ImuFrameKind::kInertial;
  p.imu.raw = frame;
  p.imu.present = frame.present;
  std::vector<std::uint8_t> bytes(kBinaryImuInertialBytes);
  bytes.resize(encode_imu_binary(p, bytes));
  return bytes;
}

ServerOptions quick_options() {
  ServerOptions o;
  o.udp_port = -1;
  o.unity_port = -1;
  o.http_port = 0;
  o.quiet = true;
  o.calibration_flow.countdown_s = 0.3;
  o.calibration_flow.hold_s = 0.6;
  o.calibration_flow.tries = 1;
  return o;
}

// GET /camera: the calibrated camera of ServerOptions::camera for the capture page, 404 without one.
TEST(ServerCamera, GetCameraGivesTheCalibratedCameraOr404) {
  {
    Server server(weights(), model(), std::nullopt, EngineOptions{}, quick_options());
    server.start();
    const HttpReply r = testing::http(server.http_port(), "GET", "/camera");
    EXPECT_EQ(r.code, 404);
    EXPECT_THAT(r.body["error"].get<std::string>(), HasSubstr("--camera FILE"));
  }
  ServerOptions options = quick_options();
  io::CameraIntrinsics camera;
  camera.K << 912.5, 0.0, 641.25, 0.0, 908.0, 359.5, 0.0, 0.0, 1.0;
  camera.width_px = 1280;
  camera.height_px = 720;
  camera.distortion = {0.125, -0.25, 0.0, 0.0, 0.0};
  camera.reprojection_rms_px = 0.375;
  camera.views = 21;
  options.camera = camera;
  Server server(weights(), model(), std::nullopt, EngineOptions{}, options);
  server.start();
  const HttpReply r = testing::http(server.http_port(), "GET", "/camera");
  ASSERT_EQ(r.code, 200);
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) EXPECT_EQ(r.body["K"][row][col].get<double>(), camera.K(row, col));
  }
  EXPECT_EQ(r.body["image_size"], nlohmann::json::array({1280, 720}));
  EXPECT_EQ(r.body["distortion"][1].get<double>(), -0.25);
  EXPECT_EQ(r.body["reprojection_rms_px"].get<double>(), 0.375);
  EXPECT_EQ(r.body["views"].get<int>(), 21);
}

TEST(ServerCalibration, ViewerFlowCalibratesInstallsAndSaves) {
  const fs::path out = fs::temp_directory_path() / ("robustcap_server_calib_" + std::to_string(::getpid()) + ".json");
  ServerOptions options = quick_options();
  options.calibration_output = out.string();
  Server server(weights(), model(), std::nullopt, EngineOptions{}, options);
  server.start();
  const int port = server.http_port();
  HttpReply r = http(port, "GET");
  ASSERT_EQ(r.code, 200);
  EXPECT_EQ(r.body["phase"], "idle");
  EXPECT_EQ(r.body["installed"], false);
  std::mt19937_64 rng(21);
  const Rig rig(rng);
  // Without a calibration the engine refuses inertial packets.
  EXPECT_FALSE(server.submit(inertial_packet(rig.frame(hold_pose_bone_orientations(HoldPose::kNPose), rng, 0.f, 0.f), 0),
                             Transport::kUdp)
                   .ok());
  r = http(port, "POST", R"({"pose":"npose"})");
  ASSERT_EQ(r.code, 200);
  EXPECT_EQ(r.body["phase"], "countdown");
  EXPECT_EQ(r.body["step"], "model-axes");
  EXPECT_EQ(r.body["pose"], "n-pose");
  EXPECT_THAT(r.body["prompt"].get<std::string>(), HasSubstr("x forward, y left, z up"));

  std::set<std::string> phases;
  std::uint32_t seq = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  for (int k = 0; std::chrono::steady_clock::now() < deadline; ++k) {
    if (k % 6 == 0) {
      r = http(port, "GET");
      ASSERT_EQ(r.code, 200);
      phases.insert(r.body["phase"].get<std::string>());
      if (r.body["phase"] == "done" || r.body["phase"] == "failed") break;
    }
    const std::string step = r.body["step"];
    RawImuFrame f;
    if (step == "model-axes") f = rig.reference_frame(0, model_R_sensor_axes_aligned(), rng, 0.3f);
    else if (step == "camera-axes")
      f = rig.reference_frame(0, Mat3f(rig.camera_R_model().transpose() * sensor_R_camera_axes_aligned().transpose()), rng, 0.3f);
    else f = rig.frame(hold_pose_bone_orientations(HoldPose::kNPose), rng, 0.3f, 0.02f);
    // Refused by the engine until the calibration is installed (it may be, inside this very call).
    (void)server.submit(inertial_packet(f, seq++), Transport::kUdp);
    std::this_thread::sleep_for(std::chrono::microseconds(16667));
  }
  ASSERT_EQ(r.body["phase"], "done") << r.body.dump();
  EXPECT_TRUE(phases.count("countdown") && phases.count("holding"));
  EXPECT_EQ(r.body["installed"], true);
  ASSERT_EQ(r.body["residual_deg"].size(), 6u);
  for (const auto& residual : r.body["residual_deg"]) EXPECT_LT(residual.get<double>(), 1.5);
  const Calibration saved = load_calibration(out);
  EXPECT_EQ(saved.pose, HoldPose::kNPose);
  for (int i = 0; i < body::kNumImus; ++i) EXPECT_LT(angle_deg(saved.sensor_R_bone[i], rig.sensor_R_bone[i]), 1.0) << i;
  // Installed: inertial packets now drive the estimator.
  const auto poses = server.counters().poses.load();
  for (int k = 0; k < 3; ++k)
    EXPECT_TRUE(server.submit(inertial_packet(rig.frame(hold_pose_bone_orientations(HoldPose::kNPose), rng, 0.3f, 0.0f), seq++),
                              Transport::kUdp)
                    .ok());
  EXPECT_EQ(server.counters().poses.load(), poses + 3);
  server.stop();
  fs::remove(out);
}

TEST(ServerCalibration, NoReadingsFailsWithTheNamedStep) {
  Server server(weights(), model(), std::nullopt, EngineOptions{}, quick_options());
  server.start();
  ASSERT_EQ(http(server.http_port(), "POST").code, 200);
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));  // countdown + hold, nothing sent
  const HttpReply r = http(server.http_port(), "GET");
  EXPECT_EQ(r.body["phase"], "failed");
  EXPECT_THAT(r.body["message"].get<std::string>(), HasSubstr("model-axes hold: 0 readings"));
  EXPECT_EQ(r.body["installed"], false);
}

TEST(ServerCalibration, BadRequestsAndRecordingAreRefused) {
  Server server(weights(), model(), std::nullopt, EngineOptions{}, quick_options());
  server.start();
  const int port = server.http_port();
  HttpReply r = http(port, "POST", R"({"pose":"a-pose"})");
  EXPECT_EQ(r.code, 400);
  EXPECT_THAT(r.body["error"].get<std::string>(), HasSubstr("expected {\"pose\""));
  EXPECT_EQ(http(port, "POST", "not json").code, 400);
  EXPECT_EQ(http(port, "PUT").code, 400);
  EXPECT_EQ(http(port, "GET").body["phase"], "idle");  // nothing was started

  ServerOptions recording = quick_options();
  recording.record_path = (fs::temp_directory_path() / ("robustcap_calib_rec_" + std::to_string(::getpid()) + ".rec")).string();
  {
    Server recorder(weights(), model(), std::nullopt, EngineOptions{}, recording);
    recorder.start();
    r = http(recorder.http_port(), "POST");
    EXPECT_EQ(r.code, 409);
    EXPECT_THAT(r.body["error"].get<std::string>(), HasSubstr("refused while recording"));
    EXPECT_THROW(recorder.start_calibration(), Error);
  }
  fs::remove(recording.record_path);
  ServerOptions bad = quick_options();
  bad.calibration_flow.hold_s = -1;
  EXPECT_THROW(Server(weights(), model(), std::nullopt, EngineOptions{}, bad), Error);
}

}  // namespace
}  // namespace robustcap::live
