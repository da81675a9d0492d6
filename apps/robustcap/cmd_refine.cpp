// robustcap refine: the offline refinement (spec §8, docs/refinement.md) of a result file against
// the sensor file it came from.
#include <cstdio>
#include <memory>
#include <string>

#include "command_registry.h"
#include "origin_option.h"
#include "refine_options.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::cli {
namespace {

struct RefineCommandArgs {
  std::string sensors;
  std::string result;
  std::string output;
  std::string body;
  std::string bvh;
  std::string origin;
  RefineArgs refine;
  bool quiet = false;
};

int run(const RefineCommandArgs& args) {
  const refine::RefineOptions options = refine_options(args.refine);
  const io::NpzFile sensor_file = io::read_npz(args.sensors);
  const fusion::SensorRecording recording = fusion::read_sensor_recording(sensor_file);
  const fusion::SequenceResult online = fusion::read_result(io::read_npz(args.result));
  const refine::RefineInputs inputs = refine_inputs(args.refine, sensor_file, recording);
  if (online.frames != recording.frames) {
    throw Error(ErrorKind::kShape, args.sensors + " has " + std::to_string(recording.frames) + " frames, " + args.result +
                                       " has " + std::to_string(online.frames) + ": expected the result of that sensor file");
  }
  const body::BodyModel body = args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  const refine::PosePrior prior = refine::load_pose_prior(args.refine.prior);
  refine::RefineReport report;
  const fusion::SequenceResult refined = refine_with_progress(body, prior, inputs, online, options, report, !args.quiet);
  fusion::write_result_file(args.output, refined);
  if (!args.bvh.empty()) {
    const eval::ResultMotionOptions frame{.origin = output_origin(args.origin),
                                          .camera_gravity = recording.gravity.value_or(fusion::EstimatorOptions{}.camera_gravity)};
    motion::save_motion(args.bvh, eval::result_to_motion(refined, body, frame), body);
  }
  if (!args.quiet) {
    std::printf("refine: %d frames -> %s (%.2f ms/frame, IMU term %s, prior %s)\n%s", recording.frames, args.output.c_str(),
                recording.frames ? 1e3 * report.seconds / recording.frames : 0.0,
                args.refine.original ? "original (no gradient)" : "rotation distance", args.refine.prior.c_str(),
                format_refine_report(report).c_str());
  }
  return 0;
}

const CommandRegistration registration("refine", 22, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<RefineCommandArgs>();
  app.description(
      "Refine a result offline (spec 8, docs/refinement.md): a temporal SMPLify-style fit of every frame's\n"
      "pose and root position to the sensor file's 2D landmarks in pixels (robust reprojection with the\n"
      "camera's K), with a pose prior, an angle prior, 3D consistency with the online estimate, agreement with\n"
      "the IMU orientations and 2D/3D smoothness; Ceres' Levenberg-Marquardt over windows of frames. Frames\n"
      "without any landmark keep the online pose. Prints each term's cost before and after.");
  app.add_option("sensors", args->sensors, "Sensor file (.npz) the result was computed from (with cam_K, or pass --K)")
      ->required()->check(CLI::ExistingFile);
  app.add_option("result", args->result, "Result file (.npz) of `run`, `replay -o` or `take export`")
      ->required()->check(CLI::ExistingFile);
  app.add_option("-o,--output", args->output, "Refined result file (.npz) to write")->required();
  app.add_option("--body", args->body, "SMPL body model converted to .npz; default: the built-in body (as for `run`)")
      ->check(CLI::ExistingFile);
  app.add_option("--bvh", args->bvh, "Also write the refined motion as .bvh (Y up) or .npz (AMASS, Z up)");
  add_origin_option(app, args->origin);
  add_refine_options(app, args->refine);
  app.add_flag("-q,--quiet", args->quiet, "No progress bar or summary");
  return [args] { return run(*args); };
});

}  // namespace
}  // namespace robustcap::cli
