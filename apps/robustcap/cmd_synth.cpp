// robustcap synth: a sensor file (six virtual IMUs + 2D keypoints, camera frame) from a motion.
#include <cstdint>
#include <cstdio>
#include <optional>
#include <random>
#include <string>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/imu_synthesis.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::cli {
namespace {

struct SynthArgs {
  std::string motion;
  std::string output;
  std::string procedural;
  int frames = 600;
  std::uint64_t seed = 0;
  std::string camera = "random";
  std::string vision = "none";
  int acc_smooth = 2;
  std::string confidence_bank;
  bool first_tran = false;
  std::string body;
  double fps = 60.0;
  bool quiet = false;
};

int run_synth(const SynthArgs& args) {
  if (args.motion.empty() == args.procedural.empty()) {
    throw Error(ErrorKind::kUsage, "synth: expected exactly one of MOTION or --procedural walk, got " +
                                       std::string(args.motion.empty() ? "neither" : "both"));
  }
  const body::BodyModel model =
      args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  motion::Motion motion;
  if (!args.procedural.empty()) {
    if (args.procedural != "walk") {
      throw Error(ErrorKind::kUsage, "--procedural: expected walk, got '" + args.procedural + "'");
    }
    synth::WalkOptions walk;
    walk.frames = args.frames;
    walk.fps = args.fps > 0 ? args.fps : 60.0;
    motion = synth::make_walking_motion(walk);
  } else {
    motion = motion::load_motion(args.motion, model);
    if (args.fps > 0 && std::abs(motion.fps - args.fps) > 1e-6) motion = motion::resample(motion, args.fps);
  }
  if (motion.frames() < 1) throw Error(ErrorKind::kValue, motion.source + ": expected at least 1 frame, got 0");

  synth::SensorSynthesisOptions options;
  options.acceleration.smoothing = args.acc_smooth;
  options.write_first_tran = args.first_tran;
  options.validate();

  // One engine for everything, drawn in a fixed order: camera, episodes, then the synthesis.
  std::mt19937_64 rng(args.seed);
  synth::Camera camera;
  if (args.camera == "random") {
    synth::PosedSequence posed;
    synth::pose_sequence(model, motion, posed);
    camera = synth::random_camera(synth::RandomCameraOptions{}, posed.joints, posed.joints[0], rng);
  } else {
    camera = synth::load_camera_json(args.camera);
  }
  const auto episodes = synth::failure_episodes_from_text(args.vision, motion.frames(), motion.fps, rng);
  std::optional<synth::ConfidenceBank> bank;
  if (!args.confidence_bank.empty()) bank = synth::ConfidenceBank::load_npy(args.confidence_bank);

  synth::SensorSequence sequence;
  synth::synthesize_sensors(model, motion, camera, episodes, bank ? &*bank : nullptr, options, rng, sequence);
  sequence.seed = args.seed;
  io::write_npz(args.output, synth::to_sensor_npz(sequence));
  if (!args.quiet) {
    double mean = 0.0;
    for (const auto& k : sequence.kp2d) mean += k.z();
    mean /= std::max<std::size_t>(1, sequence.kp2d.size());
    std::fprintf(stderr, "synth: %d frames at %.6g fps, %zu vision episodes, mean confidence %.3f -> %s\n",
                 sequence.frames, sequence.fps, episodes.size(), mean, args.output.c_str());
  }
  return 0;
}

const CommandRegistration registration("synth", 30, [](CLI::App& app) -> RunFunction {
  app.description(
      "Synthesise a sensor file from a motion: six virtual IMUs (orientation = global rotation of the IMU's "
      "bone, free acceleration by spec §6.1) and 33 MediaPipe-style 2D keypoints with confidences, all in the "
      "frame of one camera, plus ground truth (docs/architecture.md sensor-file contract).");
  auto args = std::make_shared<SynthArgs>();
  app.add_option("MOTION", args->motion,
                 "motion file the motion layer reads: .bvh, .amc (with its .asf) or AMASS .npz; resampled to --fps");
  app.add_option("-o,--output", args->output, "sensor file to write (.npz)")->required();
  app.add_option("--procedural", args->procedural,
                 "use a built-in procedural motion instead of MOTION: 'walk' (a turning walk)");
  app.add_option("--frames", args->frames, "frames of the procedural motion")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--seed", args->seed, "seed of every random draw (camera, vision episodes, confidences, noise); "
                                       "the same seed gives the same file")->capture_default_str();
  app.add_option("--camera", args->camera,
                 "'random' (spec §6.7: yaw +-180, pitch +-30, roll +-5 degrees, body 3-8 m in front, 1920x1080, "
                 "f = 1000 px) or a camera JSON file {K, image_size, R_cw, t_cw}")->capture_default_str();
  app.add_option("--vision", args->vision,
                 "vision failures: none, light, heavy, or a list such as "
                 "'occlude:left_arm:120-200,dark:300-360,lost:400-430,out:500-560' (frames FIRST-END, END exclusive; "
                 "parts head, torso, left_arm, right_arm, left_leg, right_leg)")->capture_default_str();
  app.add_option("--acc-smooth", args->acc_smooth, "acceleration smoothing factor n of spec §6.1 (the authors' code: 2)")
      ->capture_default_str();
  app.add_option("--confidence-bank", args->confidence_bank,
                 "recorded confidences [N,33] .npy to draw per-frame confidences from (spec §6.7 step 6) instead of "
                 "the parametric model (docs/confidence-model.md)");
  app.add_flag("--first-tran", args->first_tran,
               "write first_tran (the frame-0 root position in the camera frame) and first_frame = false");
  app.add_option("--body", args->body, "SMPL model .npz (body-default.md §2); default: the built-in body");
  app.add_option("--fps", args->fps, "frame rate to resample MOTION to (0 = keep the file's rate)")->capture_default_str();
  app.add_flag("-q,--quiet", args->quiet, "print nothing on success");
  return [args] { return run_synth(*args); };
});

}  // namespace
}  // namespace robustcap::cli
