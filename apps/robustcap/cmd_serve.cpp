// robustcap serve: the live server (include/robustcap/live/server.h).
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <optional>
#include <string>
#include <thread>

#include "command_registry.h"
#include "default_model.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/live/calibration.h"
#include "robustcap/live/server.h"

namespace robustcap::cli {
namespace {

struct ServeArgs {
  std::string weights, body, calibration;
  live::ServerOptions server;
  int max_subjects = 4;
  bool paper_options = false;
  double duration_s = 0;
};

int run_serve(ServeArgs& args) {
  // Signals are taken by sigwait below: block them before any thread starts.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  const fusion::MethodWeights weights = fusion::MethodWeights::load(args.weights);
  const body::BodyModel body = args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  std::optional<live::Calibration> calibration;
  if (!args.calibration.empty()) calibration = live::load_calibration(args.calibration);
  live::EngineOptions engine;
  engine.max_subjects = args.max_subjects;
  if (args.paper_options) engine.estimator = fusion::EstimatorOptions{};
  args.server.weights_name = std::filesystem::path(args.weights).filename().string();
  live::Server server(weights, body, calibration, engine, args.server);
  server.start();
  const std::string host = args.server.bind_address;
  std::printf("serve: udp %s:%d, http http://%s:%d/ (viewer; /stats), unity %s:%d, vmc %s, recording %s\n", host.c_str(),
              server.udp_port(), host.c_str(), server.http_port(), host.c_str(), server.unity_port(),
              args.server.vmc_target.empty() ? "off" : args.server.vmc_target.c_str(),
              args.server.record_path.empty() ? "off" : args.server.record_path.c_str());
  std::fflush(stdout);
  if (args.duration_s > 0) {
    timespec timeout{static_cast<time_t>(args.duration_s), static_cast<long>((args.duration_s - static_cast<time_t>(args.duration_s)) * 1e9)};
    sigtimedwait(&signals, nullptr, &timeout);
  } else {
    int sig = 0;
    sigwait(&signals, &sig);
  }
  server.stop();
  std::printf("%s\n", server.stats_line().c_str());
  return 0;
}

const CommandRegistration registration("serve", 60, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<ServeArgs>();
  app.description(
      "Run the live server: IMU and keypoint packets in (UDP and WebSocket /ws/capture; binary, JSON or the\n"
      "authors' ASCII format, include/robustcap/live/packets.h), poses out to WebSocket viewers (/ws/viewer,\n"
      "page at /), VMC (OSC over UDP) and the authors' Unity TCP stream. Stops on SIGINT/SIGTERM.");
  args->weights = default_model_path();
  app.add_option("--weights", args->weights,
                 "Method weights (.pt or .safetensors); default: the bundled model, " + std::string(kDefaultModel))
      ->check(CLI::ExistingFile);
  app.add_option("--body", args->body, "SMPL body model .npz; default: the built-in body")->check(CLI::ExistingFile);
  app.add_option("--calibration", args->calibration,
                 "Calibration file from `robustcap calibrate` (needed for inertial IMU packets; sets gravity)")
      ->check(CLI::ExistingFile);
  app.add_option("--calibration-out", args->server.calibration_output,
                 "Save a calibration finished in the viewer (POST /calibration) to FILE");
  app.add_option("--calibration-countdown-s", args->server.calibration_flow.countdown_s,
                 "Viewer calibration: seconds between a step's prompt and its hold")
      ->capture_default_str();
  app.add_option("--calibration-hold-s", args->server.calibration_flow.hold_s,
                 "Viewer calibration: seconds of still readings per hold")
      ->capture_default_str();
  app.add_option("--bind", args->server.bind_address, "Address every socket binds (loopback unless you expose it)")
      ->capture_default_str();
  app.add_option("--udp-port", args->server.udp_port, "UDP port for sensor packets (0: any free port, -1: off)")
      ->capture_default_str();
  app.add_option("--http-port", args->server.http_port, "HTTP/WebSocket port (0: any free port, -1: off)")->capture_default_str();
  app.add_option("--vmc", args->server.vmc_target, "Send VMC (OSC/UDP) to HOST:PORT, e.g. 127.0.0.1:39539");
  app.add_option("--unity-port", args->server.unity_port, "TCP port of the authors' Unity stream (0: any, -1: off)")
      ->capture_default_str();
  app.add_option("--record", args->server.record_path,
                 "Record inputs and outputs to FILE (append-only, one write per record; `robustcap replay FILE`)");
  app.add_option("--max-subjects", args->max_subjects, "Subject ids 0..N-1, one estimator each on the shared weights")
      ->capture_default_str();
  app.add_option("--max-packet-bytes", args->server.max_packet_bytes, "Larger packets are dropped and counted")
      ->capture_default_str();
  app.add_option("--stats-interval", args->server.stats_log_interval_s, "Seconds between stats lines on stderr (0: none)")
      ->capture_default_str();
  app.add_flag("--paper-options", args->paper_options,
               "Use the paper's estimator settings instead of the live demo's (spec 5.3; `run` without --live)");
  app.add_option("--duration-s", args->duration_s, "Stop by itself after this many seconds (0: run until a signal)")
      ->capture_default_str();
  app.add_flag("-q,--quiet", args->server.quiet, "No periodic stats lines");
  return [args] { return run_serve(*args); };
});

}  // namespace
}  // namespace robustcap::cli
