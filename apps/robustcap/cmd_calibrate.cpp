// robustcap calibrate: the guided calibration of spec §10.4 in the terminal
// (include/robustcap/live/calibration_flow.h), over the IMU packets of include/robustcap/live/packets.h.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/endpoint.h"
#include "robustcap/base/error.h"
#include "robustcap/live/calibration_flow.h"
#include "robustcap/live/packets.h"

namespace robustcap::cli {
namespace {

struct CalibrateArgs {
  std::string listen = "127.0.0.1:9999", pose = "tpose", output = "calibration.json", frames_from;
  live::CalibrationFlowOptions flow;
  int subject = 0;
  bool quiet_packets = false;
};

// Closes the socket on every exit path (the run function throws for bad input).
struct Socket {
  int fd = -1;
  ~Socket() {
    if (fd >= 0) ::close(fd);
  }
};

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void line(const std::string& text) {
  std::printf("%s\n", text.c_str());
  std::fflush(stdout);  // a person (or a test) reads each prompt as it comes
}

std::string fixed(double v, int digits = 2) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string imu_label(int i) { return "IMU " + std::to_string(i) + " (" + std::string(body::imu_name(i)) + ")"; }

void print_success(const live::CalibrationFlow& flow) {
  const live::StepSummary& s = flow.step_summary();
  const double limit = flow.options().calibration.stillness.max_angular_spread_deg;
  if (s.step != live::CalibrationStep::kBodyPose) {
    const int ref = flow.options().calibration.reference_imu;
    line("  ok: " + imu_label(ref) + " spread " + fixed(s.imus[ref].angular_spread_deg) + " deg (limit " + fixed(limit) +
         "), " + std::to_string(s.imus[ref].samples) + " readings");
    return;
  }
  int worst = 0;
  for (int i = 1; i < body::kNumImus; ++i)
    if (s.imus[i].angular_spread_deg > s.imus[worst].angular_spread_deg) worst = i;
  line("  ok: all 6 IMUs still, largest spread " + fixed(s.imus[worst].angular_spread_deg) + " deg (" + imu_label(worst) +
       ", limit " + fixed(limit) + "), " + std::to_string(s.readings) + " readings");
}

int run_calibrate(CalibrateArgs& a) {
  live::HoldPose pose;
  if (!live::parse_hold_pose(a.pose, pose))
    throw Error(ErrorKind::kValue, "--pose: expected tpose or npose, got '" + a.pose + "'");
  a.flow.calibration.pose = pose;
  if (a.subject < 0 || a.subject > 65535)
    throw Error(ErrorKind::kValue, "--subject: expected 0..65535, got " + std::to_string(a.subject));
  const Endpoint listen = parse_endpoint(a.listen, "--listen", 0);
  const std::string& host = listen.host;
  const int port = listen.port;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  if (::inet_pton(AF_INET, host.c_str(), &address.sin_addr) != 1)
    throw Error(ErrorKind::kValue, "--listen: expected an IPv4 address, got '" + host + "'");

  // Kept frames: with --skip-frame-poses the inertial frame comes from an earlier calibration.
  live::Mat3f model_R_inertial = live::Mat3f::Identity(), camera_R_inertial = live::Mat3f::Identity();
  if (a.flow.skip_frame_poses) {
    const std::string from = a.frames_from.empty() ? a.output : a.frames_from;
    if (!std::filesystem::exists(from))
      throw Error(ErrorKind::kMissing, "--skip-frame-poses: expected an earlier calibration in '" + from +
                                           "' (--frames-from FILE), got no such file");
    const live::Calibration earlier = live::load_calibration(from);
    model_R_inertial = earlier.model_R_inertial;
    camera_R_inertial = earlier.camera_R_inertial;
  }
  live::CalibrationFlow flow(a.flow, model_R_inertial, camera_R_inertial);  // validates the options

  Socket socket;
  socket.fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (socket.fd < 0) throw Error(ErrorKind::kIo, std::string("--listen: socket: ") + std::strerror(errno));
  if (::bind(socket.fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0)
    throw Error(ErrorKind::kIo, "--listen: cannot bind " + a.listen + ": " + std::strerror(errno));
  sockaddr_in bound{};
  socklen_t bound_size = sizeof bound;
  ::getsockname(socket.fd, reinterpret_cast<sockaddr*>(&bound), &bound_size);
  line("calibrate: listening on udp " + host + ":" + std::to_string(ntohs(bound.sin_port)) + " for subject " +
       std::to_string(a.subject) + " (" + std::to_string(flow.step_count()) + " steps, " + fixed(a.flow.countdown_s, 1) +
       " s countdown, " + fixed(a.flow.hold_s, 1) + " s hold, " + std::to_string(a.flow.tries) + " tries each)");

  std::vector<std::uint8_t> buffer(65536);
  live::Packet packet;
  std::uint64_t inertial = 0, camera_frame = 0, malformed = 0;
  flow.start(now_ns());
  while (flow.phase() != live::FlowPhase::kDone && flow.phase() != live::FlowPhase::kFailed) {
    for (live::FlowEvent e = flow.advance(now_ns()); e != live::FlowEvent::kNone; e = flow.advance(now_ns())) {
      switch (e) {
        case live::FlowEvent::kStepStarted:
          line("step " + std::to_string(flow.step_number()) + "/" + std::to_string(flow.step_count()) + " (" +
               std::string(live::to_string(flow.step())) + "): " + flow.prompt());
          break;
        case live::FlowEvent::kCountdownTick:
          if (const int s = flow.countdown_left_s(now_ns()); s > 0) line("  " + std::to_string(s) + "...");
          break;
        case live::FlowEvent::kHoldStarted: line("  hold still (" + fixed(a.flow.hold_s, 1) + " s)"); break;
        case live::FlowEvent::kStepSucceeded: print_success(flow); break;
        case live::FlowEvent::kStepRetry:
          line("  failed (try " + std::to_string(flow.attempt() - 1) + "/" + std::to_string(a.flow.tries) + "): " + flow.message());
          line("  retry: " + flow.prompt());
          break;
        case live::FlowEvent::kGaveUp:
          line("  failed (try " + std::to_string(flow.attempt()) + "/" + std::to_string(a.flow.tries) + "): " + flow.message());
          break;
        case live::FlowEvent::kFinished:
        case live::FlowEvent::kNone: break;
      }
    }
    if (flow.phase() == live::FlowPhase::kDone || flow.phase() == live::FlowPhase::kFailed) break;
    pollfd p{socket.fd, POLLIN, 0};
    if (::poll(&p, 1, 5) <= 0) continue;
    // Drain what is queued; the flow's clock is checked again before the next batch.
    for (int k = 0; k < 64; ++k) {
      const ssize_t n = ::recv(socket.fd, buffer.data(), buffer.size(), MSG_DONTWAIT);
      if (n < 0) break;
      if (!live::parse_packet(std::span<const std::uint8_t>(buffer.data(), static_cast<std::size_t>(n)), packet)) {
        ++malformed;
        continue;
      }
      if (packet.type != live::PacketType::kImu && packet.type != live::PacketType::kAuthorsFrame) continue;
      if (packet.subject != a.subject) continue;
      if (packet.type == live::PacketType::kAuthorsFrame || packet.imu.kind != live::ImuFrameKind::kInertial) {
        if (camera_frame++ == 0 && !a.quiet_packets)
          line("  note: ignoring IMU packets with camera-frame readings: calibration needs raw inertial readings "
               "(binary flags bit 0, JSON \"frame\":\"inertial\")");
        continue;
      }
      ++inertial;
      flow.feed(packet.imu.raw);
    }
  }
  line("calibrate: " + std::to_string(inertial) + " inertial IMU packets, " + std::to_string(camera_frame) +
       " camera-frame ignored, " + std::to_string(malformed) + " malformed");
  if (flow.phase() == live::FlowPhase::kFailed) {
    const std::string why = "step " + std::to_string(flow.step_number()) + " (" + std::string(live::to_string(flow.step())) +
                            ") failed " + std::to_string(a.flow.tries) + " times: " + flow.message();
    line("calibration failed: " + why);
    std::fprintf(stderr, "robustcap: calibration failed: %s\n", why.c_str());
    return 1;
  }
  const live::Calibration& c = *flow.result();
  line("per-IMU residuals (RMS angle of the " + std::string(live::to_string(c.pose)) + " hold from its mean):");
  for (int i = 0; i < body::kNumImus; ++i) line("  " + imu_label(i) + ": " + fixed(c.residual_deg[i]) + " deg");
  live::save_calibration(a.output, c);
  line("wrote " + a.output + " (robustcap serve --calibration " + a.output + ")");
  return 0;
}

const CommandRegistration registration("calibrate", 59, [](CLI::App& app) -> RunFunction {
  auto a = std::make_shared<CalibrateArgs>();
  app.description(
      "Guided calibration (spec 10.4, Eq. 3-6) from raw IMU packets (inertial readings: sensor quaternion R_IS and\n"
      "free acceleration in the inertial frame; binary or JSON of include/robustcap/live/packets.h). Three\n"
      "steps, each a prompt, a countdown, a still hold and the result: (1) IMU 0 held with x forward, y left,\n"
      "z up; (2) IMU 0 held with x up, y right, z forward (camera pose); (3) all IMUs worn, T-pose or N-pose.\n"
      "A hold in which an IMU moves or is missing is retried. No key presses: it proceeds on the countdown.\n"
      "Writes the file `robustcap serve --calibration FILE` loads. Exit code 0: written; 1: a step failed\n"
      "--tries times; 2: bad options.");
  app.add_option("--listen", a->listen, "UDP address HOST:PORT to receive IMU packets on (port 0: any free port, printed)")
      ->capture_default_str();
  app.add_option("--pose", a->pose, "Pose of the last step: tpose (arms out) or npose (arms down)")->capture_default_str();
  app.add_option("--hold-s", a->flow.hold_s, "Seconds of readings collected per hold")->capture_default_str();
  app.add_option("--countdown-s", a->flow.countdown_s, "Seconds between a prompt and its hold (get into position)")
      ->capture_default_str();
  app.add_option("--tries", a->flow.tries, "Holds per step before giving up")->capture_default_str();
  app.add_option("-o,--output", a->output, "Calibration JSON to write")->capture_default_str();
  app.add_flag("--skip-frame-poses", a->flow.skip_frame_poses,
               "Skip steps 1 and 2: keep the inertial-to-model and inertial-to-camera rotations of an earlier\n"
               "calibration (--frames-from, default the -o file) and redo only the body pose");
  app.add_option("--frames-from", a->frames_from, "Earlier calibration whose frames --skip-frame-poses keeps");
  app.add_option("--subject", a->subject, "Subject id of the packets to use (others are ignored)")->capture_default_str();
  app.add_option("--rate-hz", a->flow.imu_rate_hz, "The rig's IMU rate: a hold expects hold-s * rate readings")
      ->capture_default_str();
  app.add_option("--min-fraction", a->flow.min_fraction,
                 "Fraction of the expected readings each IMU must send in a hold (fewer: missing)")
      ->capture_default_str();
  app.add_option("--max-spread-deg", a->flow.calibration.stillness.max_angular_spread_deg,
                 "Largest angle of a reading from the hold's mean orientation (more: the IMU moved)")
      ->capture_default_str();
  app.add_option("--max-acc-variance", a->flow.calibration.stillness.max_acc_variance,
                 "Largest free-acceleration variance in a hold, (m/s^2)^2 (more: the IMU shook)")
      ->capture_default_str();
  app.add_option("--reference-imu", a->flow.calibration.reference_imu, "The IMU held in steps 1 and 2 (0..5)")
      ->capture_default_str();
  app.add_flag("--acc-offset", a->flow.calibration.acc_offset,
               "Subtract each IMU's still acceleration of the body hold (Eq. 5; the authors did not)");
  app.add_flag("-q,--quiet-packets", a->quiet_packets, "No note about ignored camera-frame packets");
  return [a] { return run_calibrate(*a); };
});

}  // namespace
}  // namespace robustcap::cli
