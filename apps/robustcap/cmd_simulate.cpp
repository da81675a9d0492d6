// robustcap simulate: a simulated rig streaming synthetic sensors to `robustcap serve`.
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/endpoint.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/io/npy.h"
#include "robustcap/live/simulated_rig.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::cli {
namespace {

struct SimulateArgs {
  std::string motion, to = "127.0.0.1:9999", body, format = "binary", write_sensors, vision = "none";
  std::vector<std::string> dropouts;
  live::RigOptions rig;
  bool fast = false, realtime = false, quiet = false;
  int max_frames = 0;
  std::uint64_t seed = 1;
};

int run_simulate(SimulateArgs& a) {
  if (a.fast && a.realtime) throw Error(ErrorKind::kUsage, "simulate: expected one of --realtime and --fast, got both");
  a.rig.realtime = !a.fast;
  if (!live::parse_rig_format(a.format, a.rig.format))
    throw Error(ErrorKind::kValue, "--format: expected binary, json or authors, got '" + a.format + "'");
  for (const auto& d : a.dropouts) a.rig.dropouts.push_back(live::parse_sensor_dropout(d));
  const Endpoint to = parse_endpoint(a.to, "--to");
  const std::string& host = to.host;
  const int port = to.port;

  const body::BodyModel model = a.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(a.body);
  motion::Motion motion = motion::load_motion(a.motion, model);
  if (std::abs(motion.fps - 60.0) > 1e-6) motion = motion::resample(motion, 60.0);
  if (a.max_frames > 0 && motion.frames() > a.max_frames) {
    motion.local_rotations.resize(static_cast<std::size_t>(a.max_frames) * body::kNumJoints);
    motion.root_positions.resize(a.max_frames);
  }
  if (motion.frames() < 1) throw Error(ErrorKind::kValue, a.motion + ": expected at least 1 frame, got 0");
  std::mt19937_64 rng(a.seed);
  synth::PosedSequence posed;
  synth::pose_sequence(model, motion, posed);
  const synth::Camera camera = synth::random_camera(synth::RandomCameraOptions{}, posed.joints, posed.joints[0], rng);
  const auto episodes = synth::failure_episodes_from_text(a.vision, motion.frames(), motion.fps, rng);
  synth::SensorSynthesisOptions options;
  synth::SensorSequence sequence;
  synth::synthesize_sensors(model, motion, camera, episodes, nullptr, options, rng, sequence);
  a.rig.seed = a.seed;
  a.rig.validate(sequence.frames);
  if (!a.write_sensors.empty()) io::write_npz(a.write_sensors, synth::to_sensor_npz(live::streamed_sequence(sequence, a.rig)));
  const live::RigReport r = live::stream_sequence(sequence, a.rig, host, static_cast<int>(port));
  if (!a.quiet)
    std::fprintf(stderr, "simulate: %d frames -> %s (%s): %llu IMU, %llu keypoint, %llu session packets, %llu lost\n",
                 r.frames, a.to.c_str(), a.format.c_str(), static_cast<unsigned long long>(r.imu_packets),
                 static_cast<unsigned long long>(r.keypoint_packets), static_cast<unsigned long long>(r.session_packets),
                 static_cast<unsigned long long>(r.lost));
  return 0;
}

const CommandRegistration registration("simulate", 61, [](CLI::App& app) -> RunFunction {
  auto a = std::make_shared<SimulateArgs>();
  app.description(
      "Stream a motion as a simulated rig: six virtual IMUs at 60 Hz and 33 keypoints at 30 Hz (synth layer,\n"
      "random camera of spec 6.7), as UDP packets to `robustcap serve` (include/robustcap/live/packets.h).");
  app.add_option("MOTION", a->motion, "Motion file (.bvh, .amc, AMASS .npz); resampled to 60 Hz")->required()->check(CLI::ExistingFile);
  app.add_option("--to", a->to, "Server address HOST:PORT")->capture_default_str();
  app.add_option("--loss", a->rig.loss, "Probability that a packet is dropped (0..1)")->capture_default_str();
  app.add_option("--jitter-ms", a->rig.jitter_ms, "Each frame's packets are sent up to this many ms late (realtime only)")
      ->capture_default_str();
  app.add_option("--dropout", a->dropouts, "IMU:FIRST-END: the IMU sends nothing in those frames (repeatable)");
  app.add_flag("--realtime", a->realtime, "Pace at 60 Hz (the default)");
  app.add_flag("--fast", a->fast, "Send as fast as the receiver keeps up (a short pause between frames)");
  app.add_option("--format", a->format, "Packet encoding: binary, json or authors (spec 10.5 ASCII)")->capture_default_str();
  app.add_option("--subject", a->rig.subject, "Subject id in every packet")->capture_default_str();
  app.add_option("--keypoint-every", a->rig.keypoint_every, "A keypoint packet every N IMU frames (2: 30 Hz)")->capture_default_str();
  app.add_option("--vision", a->vision, "Vision failures: none, light, heavy or an episode list (as `synth`)")->capture_default_str();
  app.add_option("--max-frames", a->max_frames, "Stream at most this many frames (0: all)")->capture_default_str();
  app.add_option("--seed", a->seed, "Seed of the camera, the synthesis, loss and jitter")->capture_default_str();
  app.add_option("--body", a->body, "SMPL body model .npz; default: the built-in body")->check(CLI::ExistingFile);
  app.add_option("--write-sensors", a->write_sensors,
                 "Also write what the server sees (held keypoints, held dropped-out IMUs) as a sensor file for `run`");
  app.add_flag("-q,--quiet", a->quiet, "No summary line");
  return [a] { return run_simulate(*a); };
});

}  // namespace
}  // namespace robustcap::cli
