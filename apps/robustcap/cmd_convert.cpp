// robustcap convert: any motion reader to any motion writer, by extension, with resampling.
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "command_registry.h"
#include "origin_option.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/fusion/estimator_options.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"

namespace robustcap::cli {
namespace {

struct ConvertArgs {
  std::string input;
  std::string output;
  double fps = 60.0;
  std::string unit = "auto";
  bool keep_rest_frame = false;
  std::string body;
  std::string asf;
  std::string origin;
  std::string sensors;
  bool quiet = false;
};

bool is_npz(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
  return ext == ".npz";
}

// A result file of `robustcap run` or the demo, into the output frame; the gravity of the sensor
// file it came from (--sensors), else the estimator's default, as `run` would have used.
motion::Motion motion_from_result(const io::NpzFile& npz, const ConvertArgs& args, const body::BodyModel& body) {
  eval::ResultMotionOptions frame{.origin = output_origin(args.origin),
                                  .camera_gravity = fusion::EstimatorOptions{}.camera_gravity};
  if (!args.sensors.empty()) {
    const fusion::SensorRecording recording = fusion::read_sensor_recording(args.sensors);
    if (recording.gravity) frame.camera_gravity = *recording.gravity;
  }
  motion::Motion m = eval::result_to_motion(fusion::read_result(npz), body, frame);
  m.source = npz.source();
  return m;
}

int run_convert(const ConvertArgs& args) {
  motion::LoadOptions options;
  if (!motion::parse_length_unit(args.unit, options.unit)) {
    throw Error(ErrorKind::kUsage, "--unit: expected metres, cm, mm, inches, cmu or auto, got '" + args.unit + "'");
  }
  if (!(args.fps > 0)) throw Error(ErrorKind::kUsage, "--fps: expected a rate > 0, got " + std::to_string(args.fps));
  options.keep_rest_frame = args.keep_rest_frame;
  options.asf = args.asf;
  const body::BodyModel body = args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  motion::LoadReport report;
  motion::Motion source;
  std::optional<io::NpzFile> npz;
  if (is_npz(args.input)) npz = io::read_npz(args.input);
  if (npz && fusion::is_result_layout(*npz)) {
    source = motion_from_result(*npz, args, body);
    report.kind = "robustcap result, origin " + args.origin;
  } else {
    if (!args.sensors.empty())
      throw Error(ErrorKind::kUsage, "--sensors: only a result file (pose, tran) takes it; " + args.input + " is a motion file");
    source = motion::load_motion(args.input, body, options, &report);
  }
  const motion::Motion out = motion::resample(source, args.fps);
  motion::save_motion(args.output, out, body);
  if (!args.quiet) {
    std::printf("read %s (%s", args.input.c_str(), report.kind.c_str());
    if (!report.flavour.empty()) std::printf(", %s", report.flavour.c_str());
    if (!report.unit.empty()) std::printf(", unit %s", report.unit.c_str());
    if (report.dropped_rest_frame) std::printf(", rest-pose first frame dropped");
    if (report.dropped_zero_frames > 0) std::printf(", %d all-zero frames dropped", report.dropped_zero_frames);
    if (report.dropped_transient_frames > 0)
      std::printf(", %d leading transient frames dropped", report.dropped_transient_frames);
    std::printf("): %d frames at %g fps\n", source.frames(), source.fps);
    for (const std::string& w : report.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
    std::printf("wrote %s: %d frames at %g fps, %.4f s\n", args.output.c_str(), out.frames(), out.fps, out.duration_s());
  }
  return 0;
}

const CommandRegistration registration(
    "convert", 20, [](CLI::App& app) -> RunFunction {
      auto args = std::make_shared<ConvertArgs>();
      app.description(
          "Convert a motion file to another format, retargeted onto the 24-joint body and resampled.\n"
          "Readers by extension: .bvh (MotionBuilder v1/v2 and lower-case, 3ds Max, Acclaim bone names, Daz/Poser,\n"
          "MakeHuman, SMPL-named), .amc (with its .asf), .npz (AMASS layout, or a result file of run/demo: pose, tran,\n"
          "written in the output frame of --origin). Writers: .bvh (SMPL joint names) and .npz (AMASS layout, Z-up).");
      app.add_option("input", args->input, "Motion file to read (.bvh, .amc or AMASS .npz)")->required();
      app.add_option("-o,--output", args->output, "File to write (.bvh or .npz), chosen by extension")->required();
      app.add_option("--fps", args->fps, "Output frame rate in Hz; rotations slerped, positions interpolated")
          ->capture_default_str();
      app.add_option("--unit", args->unit,
                     "Length unit of the source skeleton: metres, cm, mm, inches, cmu (1/0.45 inch) or auto "
                     "(guessed from the skeleton's height; an .asf's own :units)")
          ->capture_default_str();
      app.add_flag("--keep-rest-frame", args->keep_rest_frame,
                   "Keep every frame: by default a rest-pose (T-pose) first frame and the ramp from it into the "
                   "first pose (joints turning faster than 600 deg/s in the first 0.5 s) are dropped: they are not motion");
      app.add_option("--body", args->body, "SMPL model .npz to retarget onto (default: the built-in mean body)");
      app.add_option("--asf", args->asf, "Skeleton for an .amc input (default: the .asf beside it)");
      add_origin_option(app, args->origin);
      app.add_option("--sensors", args->sensors,
                     "For a result input: the sensor file it was made from, whose gravity sets the output frame's "
                     "up (default: the estimator's default gravity, as run uses for a file without one)")
          ->check(CLI::ExistingFile);
      app.add_flag("-q,--quiet", args->quiet, "Print nothing on success");
      return [args] { return run_convert(*args); };
    });

}  // namespace
}  // namespace robustcap::cli
