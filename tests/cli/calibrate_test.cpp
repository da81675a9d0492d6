// `robustcap calibrate` end-to-end on loopback: a sender written here plays a person following the
// printed prompts (IMU 0 in the model axes, then in the camera axes, then every IMU worn in the
// T-pose) as raw inertial packets of a rig with known, random mounting offsets; the written file must
// recover those offsets within 1 degree. A rig whose IMU moves during the T-pose must be named in the
// failure and give exit code 1. Every run is bounded (short holds, `timeout`, a bounded sender).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "live/synthetic_imu_rig.h"
#include "robustcap/live/calibration.h"
#include "robustcap/live/packets.h"

#include "cli_runner.h"

namespace fs = std::filesystem;

namespace robustcap::live {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using testing::angle_deg;
using testing::Rig;
using robustcap::testing::CliResult;
using robustcap::testing::run_command;

enum class Encoding { kBinary, kJson, kCameraFrame };

// What the simulated person holds while a step's prompt is up.
using PoseForStep = std::function<RawImuFrame(int step, int frame, std::mt19937_64& rng)>;

// Runs the CLI with `args` (--listen 127.0.0.1:0 added), reads its stdout line by line, and from the
// "listening on" line on sends 60-Hz packets of PoseForStep for the step last announced ("step N/M").
CliResult run_with_sender(const std::string& args, const PoseForStep& pose, Encoding encoding) {
  std::atomic<int> port{0}, step{0};
  std::atomic<bool> stop{false};
  std::thread sender([&] {
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    std::mt19937_64 rng(77);
    std::vector<std::uint8_t> buffer(1024);
    Packet packet;
    packet.type = PacketType::kImu;
    packet.imu.kind = encoding == Encoding::kCameraFrame ? ImuFrameKind::kCamera : ImuFrameKind::kInertial;
    const auto start = std::chrono::steady_clock::now();
    for (int frame = 0; !stop.load() && frame < 60 * 60; ++frame) {
      std::this_thread::sleep_until(start + std::chrono::microseconds(16667LL * frame));
      if (port.load() == 0 || step.load() == 0) continue;
      packet.sequence = static_cast<std::uint32_t>(frame);
      packet.t_ns = 16666667LL * frame;
      packet.imu.raw = pose(step.load(), frame, rng);
      packet.imu.present = packet.imu.raw.present;
      if (encoding == Encoding::kCameraFrame)
        for (int i = 0; i < body::kNumImus; ++i) {
          packet.imu.camera_R_bone[i] = math::quaternion_to_matrix(packet.imu.raw.inertial_q_sensor[i]);
          packet.imu.acc_camera[i] = Vec3f::Zero();
        }
      std::string json;
      std::span<const std::uint8_t> bytes;
      if (encoding == Encoding::kJson) {
        json = encode_imu_json(packet);
        bytes = {reinterpret_cast<const std::uint8_t*>(json.data()), json.size()};
      } else {
        bytes = {buffer.data(), encode_imu_binary(packet, buffer)};
      }
      sockaddr_in to{};
      to.sin_family = AF_INET;
      to.sin_port = htons(static_cast<std::uint16_t>(port.load()));
      ::inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
      ::sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
    }
    ::close(fd);
  });
  const std::string command = "timeout 60 " + std::string(ROBUSTCAP_CLI) + " calibrate --listen 127.0.0.1:0 " + args;
  const CliResult run = run_command(command, [&](const std::string& text) {
    if (const auto at = text.find("listening on udp 127.0.0.1:"); at != std::string::npos)
      port = std::stoi(text.substr(at + 27));
    if (text.rfind("step ", 0) == 0) step = std::stoi(text.substr(5));
  });
  stop = true;
  sender.join();
  return run;
}

// `robustcap calibrate ARGS` with no sender, stdout and stderr together.
CliResult run_calibrate(const std::string& args) {
  return run_command("timeout 30 " + std::string(ROBUSTCAP_CLI) + " calibrate " + args + " 2>&1");
}

// The three holds of a person following the prompts; `moving_imu` >= 0 turns that IMU at 30 deg/s
// during the body pose.
PoseForStep person(const Rig& rig, HoldPose hold_pose, int moving_imu = -1) {
  return [&rig, hold_pose, moving_imu](int step, int frame, std::mt19937_64& rng) {
    constexpr float kNoiseDeg = 0.4f;
    if (step == 1) return rig.reference_frame(0, model_R_sensor_axes_aligned(), rng, kNoiseDeg);
    if (step == 2)
      return rig.reference_frame(
          0, Mat3f(rig.camera_R_model().transpose() * sensor_R_camera_axes_aligned().transpose()), rng, kNoiseDeg);
    auto bones = hold_pose_bone_orientations(hold_pose);
    if (moving_imu >= 0)
      bones[moving_imu] = bones[moving_imu] * math::rotation_x(static_cast<float>(0.5 / testing::kDeg * frame));
    return rig.frame(bones, rng, kNoiseDeg, 0.02f);
  };
}

class CalibrateCli : public ::testing::Test {
 protected:
  robustcap::testing::TestDir dir_{"robustcap_calibrate"};
};

TEST_F(CalibrateCli, RecoversMountingOffsetsWithinOneDegree) {
  for (const auto& [hold_pose, name, encoding] :
       {std::tuple{HoldPose::kTPose, "tpose", Encoding::kBinary}, std::tuple{HoldPose::kNPose, "npose", Encoding::kJson}}) {
    std::mt19937_64 rng(hold_pose == HoldPose::kTPose ? 11 : 12);
    const Rig rig(rng);
    const fs::path out = dir_ / (std::string(name) + ".json");
    const CliResult run = run_with_sender(
        "--pose " + std::string(name) + " --countdown-s 0.4 --hold-s 1 --tries 2 -o " + out.string(),
        person(rig, hold_pose), encoding);
    ASSERT_EQ(run.exit_code, 0) << run.output;
    for (const char* expected : {"step 1/3 (model-axes): hold IMU 0 (left_forearm)", "x forward, y left, z up",
                                 "step 2/3 (camera-axes): camera pose", "step 3/3 (body-pose)", "hold still (1.0 s)",
                                 "  1...", "ok: IMU 0 (left_forearm) spread", "per-IMU residuals", "wrote "})
      EXPECT_THAT(run.output, HasSubstr(expected)) << name;
    EXPECT_THAT(run.output, HasSubstr(hold_pose == HoldPose::kTPose ? "T-pose" : "N-pose"));
    EXPECT_THAT(run.output, Not(HasSubstr("failed")));
    const Calibration c = load_calibration(out);
    EXPECT_EQ(c.pose, hold_pose);
    EXPECT_LT(angle_deg(c.model_R_inertial, rig.model_R_inertial), 1.0) << name;
    EXPECT_LT(angle_deg(c.camera_R_inertial, rig.camera_R_inertial), 1.0) << name;
    for (int i = 0; i < body::kNumImus; ++i) {
      EXPECT_LT(angle_deg(c.sensor_R_bone[i], rig.sensor_R_bone[i]), 1.0) << name << " imu " << i;
      EXPECT_GT(c.residual_deg[i], 0.1) << "the residual measures the hold's sway";
      EXPECT_LT(c.residual_deg[i], 1.5);
    }
  }
}

TEST_F(CalibrateCli, ImuMovingInTheTPoseIsNamedRetriedAndFails) {
  std::mt19937_64 rng(13);
  const Rig rig(rng);
  const fs::path out = dir_ / "moved.json";
  const int moving = static_cast<int>(body::Imu::kRightLowerLeg);
  const CliResult run = run_with_sender("--countdown-s 0.3 --hold-s 1 --tries 2 -o " + out.string(),
                                     person(rig, HoldPose::kTPose, moving), Encoding::kBinary);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_THAT(run.output, HasSubstr("ok: IMU 0 (left_forearm)"));  // steps 1 and 2 passed
  EXPECT_THAT(run.output, HasSubstr("failed (try 1/2): t-pose hold: IMU 3 (right_lower_leg) moved"));
  EXPECT_THAT(run.output, HasSubstr("expected at most 3.00 deg (hold still)"));
  EXPECT_THAT(run.output, HasSubstr("retry: wear all six IMUs and stand in T-pose"));
  EXPECT_THAT(run.output, HasSubstr("failed (try 2/2)"));
  EXPECT_THAT(run.output, HasSubstr("calibration failed: step 3 (body-pose) failed 2 times"));
  EXPECT_THAT(run.output, Not(HasSubstr("IMU 2 (left_lower_leg) moved")));  // only the moving one is named
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(CalibrateCli, CameraFramePacketsAreIgnoredAndTheHoldReportsNoReadings) {
  std::mt19937_64 rng(14);
  const Rig rig(rng);
  const CliResult run = run_with_sender("--countdown-s 0.1 --hold-s 0.5 --tries 1 -o " + (dir_ / "c.json").string(),
                                     person(rig, HoldPose::kTPose), Encoding::kCameraFrame);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_THAT(run.output, HasSubstr("ignoring IMU packets with camera-frame readings"));
  EXPECT_THAT(run.output, HasSubstr("model-axes hold: 0 readings, expected at least 15"));
}

TEST_F(CalibrateCli, BadOptionsAreNamedWithExitCode2) {
  const std::string o = " -o " + (dir_ / "x.json").string();
  const auto expect = [&](const std::string& args, const std::string& text) {
    const CliResult run = run_calibrate(args + o);
    EXPECT_EQ(run.exit_code, 2) << args << "\n" << run.output;
    EXPECT_THAT(run.output, HasSubstr(text)) << args;
  };
  expect("--listen 127.0.0.1", "--listen: expected HOST:PORT");
  expect("--listen 127.0.0.1:70000", "--listen: expected a port 0..65535");
  expect("--listen nohost:0", "--listen: expected an IPv4 address");
  expect("--listen 127.0.0.1:0 --pose apose", "--pose: expected tpose or npose, got 'apose'");
  expect("--listen 127.0.0.1:0 --hold-s 0", "hold_s: expected > 0");
  expect("--listen 127.0.0.1:0 --tries 0", "tries: expected 1..100");
  expect("--listen 127.0.0.1:0 --reference-imu 7", "reference_imu: expected 0..5");
  expect("--listen 127.0.0.1:0 --skip-frame-poses", "--skip-frame-poses: expected an earlier calibration");
  const CliResult help = run_calibrate("--help");
  EXPECT_EQ(help.exit_code, 0);
  for (const char* option : {"--listen", "--pose", "--hold-s", "--countdown-s", "--tries", "--output",
                             "--skip-frame-poses", "--frames-from", "Exit code"})
    EXPECT_THAT(help.output, HasSubstr(option));
}

TEST_F(CalibrateCli, SkipFramePosesKeepsTheEarlierFramesAndRedoesTheBones) {
  std::mt19937_64 rng(15);
  const Rig rig(rng);
  // The earlier calibration: true frames, wrong (identity) mountings.
  Calibration earlier;
  earlier.model_R_inertial = rig.model_R_inertial;
  earlier.camera_R_inertial = rig.camera_R_inertial;
  const fs::path from = dir_ / "earlier.json", out = dir_ / "new.json";
  save_calibration(from, earlier);
  const CliResult run = run_with_sender("--skip-frame-poses --frames-from " + from.string() +
                                         " --countdown-s 0.2 --hold-s 1 -o " + out.string(),
                                     [&](int, int frame, std::mt19937_64& r) {
                                       return person(rig, HoldPose::kTPose)(3, frame, r);
                                     },
                                     Encoding::kBinary);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("step 1/1 (body-pose)"));
  EXPECT_THAT(run.output, Not(HasSubstr("model-axes")));
  const Calibration c = load_calibration(out);
  EXPECT_EQ(c.model_R_inertial, earlier.model_R_inertial);
  EXPECT_EQ(c.camera_R_inertial, earlier.camera_R_inertial);
  for (int i = 0; i < body::kNumImus; ++i) EXPECT_LT(angle_deg(c.sensor_R_bone[i], rig.sensor_R_bone[i]), 1.0) << i;
}

}  // namespace
}  // namespace robustcap::live
