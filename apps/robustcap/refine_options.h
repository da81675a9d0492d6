#pragma once
// The refinement's options (spec §8, docs/refinement.md) as every command that refines shows them:
// `refine`, and `--refine` on `run`, `demo`, `eval --dataset` and `take export`. One struct, one
// set of flags, one way of printing the per-term costs.
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "default_model.h"
#include "progress_bar.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"
#include "robustcap/refine/pose_prior.h"
#include "robustcap/refine/refinement.h"

namespace robustcap::cli {

inline constexpr const char* kDefaultPrior = "models/pose_prior.npz";
inline std::string default_prior_path() { return (data_root() / kDefaultPrior).string(); }

struct RefineArgs {
  bool original = false;  // --refine-original: the original objective (IMU term without gradient)
  std::string prior;      // --prior
  std::string K;          // --K fx,fy,cx,cy: intrinsics when the sensor file has no cam_K
  refine::RefineOptions options;
};

// Adds the refinement's options to `app` in their own --help group. The names (--w-*, --refine-*,
// --prior) stay clear of the host command's own options. `with_K`: the command reads sensor files
// that may lack the camera's intrinsics (--K then gives them).
inline void add_refine_options(CLI::App& app, RefineArgs& args, bool with_K = true, const std::string& group = "Refinement (spec 8)") {
  args.prior = default_prior_path();
  auto& w = args.options.weights;
  app.add_option("--prior", args.prior,
                 "Pose prior: robustcap's .npz (`robustcap prior fit`) or SMPLify's gmm_08.pkl; default: the bundled " +
                     std::string(kDefaultPrior))
      ->check(CLI::ExistingFile)->group(group);
  if (with_K) app.add_option("--K", args.K, "Camera intrinsics fx,fy,cx,cy in pixels, when the sensor file has no cam_K")->group(group);
  app.add_flag("--refine-original", args.original,
               "The original objective: the IMU term as a constant (no gradient, as in the authors' code) instead of "
               "a rotation distance with its gradient")
      ->group(group);
  app.add_option("--w-reprojection", w.reprojection, "Weight of the robust 2D reprojection term (its square multiplies it)")
      ->capture_default_str()->group(group);
  app.add_option("--w-pose-prior", w.pose_prior, "Weight of the Gaussian-mixture pose prior")->capture_default_str()->group(group);
  app.add_option("--w-angle-prior", w.angle_prior, "Weight of the elbow/knee angle prior")->capture_default_str()->group(group);
  app.add_option("--w-consistency", w.consistency_3d, "Weight of 3D consistency with the online landmarks")
      ->capture_default_str()->group(group);
  app.add_option("--w-imu", w.imu, "Weight of the IMU orientation term")->capture_default_str()->group(group);
  app.add_option("--w-smooth-2d", w.smooth_2d, "Weight of the 2D (pixel) smoothness term")->capture_default_str()->group(group);
  app.add_option("--w-smooth-3d", w.smooth_3d, "Weight of the 3D smoothness term")->capture_default_str()->group(group);
  app.add_option("--robust-sigma", args.options.robust_sigma_px, "Geman-McClure scale of the reprojection term, pixels")
      ->capture_default_str()->group(group);
  app.add_option("--refine-window", args.options.window_frames, "Frames solved together (windows chain through their last frame)")
      ->capture_default_str()->group(group);
  app.add_option("--refine-translation-iterations", args.options.translation_iterations,
                 "First stage: Levenberg-Marquardt iterations per window on the root positions alone (0 = none)")
      ->capture_default_str()->group(group);
  app.add_option("--refine-iterations", args.options.max_iterations,
                 "Second stage: Levenberg-Marquardt iterations per window on poses and positions (0 = none)")
      ->capture_default_str()->group(group);
  app.add_option("--refine-max-step", args.options.max_step,
                 "Largest step of the second stage (trust-region radius, rad and m): what keeps the fit near the "
                 "online estimate")
      ->capture_default_str()->group(group);
  app.add_flag("--use-head", args.options.use_head, "Also fit the eye, ear and mouth landmarks (1-9)")->group(group);
}

inline refine::RefineOptions refine_options(const RefineArgs& args) {
  refine::RefineOptions options = args.options;
  options.imu_term = args.original ? refine::ImuTerm::kOriginal : refine::ImuTerm::kRotationDistance;
  options.validate();
  return options;
}

// The refinement's inputs from a sensor file: K from --K, else the file's cam_K (a clear error
// naming the file when it has neither). The spans point into `recording`: keep it alive.
inline refine::RefineInputs refine_inputs(const RefineArgs& args, const io::NpzFile& sensor_file,
                                          const fusion::SensorRecording& recording) {
  return refine::inputs_of(recording, args.K.empty() ? refine::read_camera_intrinsics(sensor_file) : refine::parse_intrinsics(args.K),
                           sensor_file.source());
}

// "term  before  after" lines, then the reprojection error in pixels.
inline std::string format_refine_report(const refine::RefineReport& report) {
  std::string out;
  char line[160];
  std::snprintf(line, sizeof line, "  %-16s %14s %14s\n", "term", "before", "after");
  out += line;
  for (int k = 0; k < refine::kNumTerms; ++k) {
    std::snprintf(line, sizeof line, "  %-16s %14.4g %14.4g\n", std::string(refine::to_string(static_cast<refine::Term>(k))).c_str(),
                  report.before.value[static_cast<std::size_t>(k)], report.after.value[static_cast<std::size_t>(k)]);
    out += line;
  }
  std::snprintf(line, sizeof line, "  %-16s %14.4g %14.4g\n", "total", report.before.total(), report.after.total());
  out += line;
  std::snprintf(line, sizeof line, "  reprojection of the visible landmarks: %.2f px -> %.2f px; %d of the frames fitted, %d windows, %.2f s%s\n",
                report.reprojection_px_before, report.reprojection_px_after, report.frames_fitted, report.windows,
                report.seconds, report.gated ? " (gated: frame 0 reprojects too badly, the online result is kept)" : "");
  out += line;
  return out;
}

// Refines with a progress bar over windows (when `show_progress`).
inline fusion::SequenceResult refine_with_progress(const body::BodyModel& body, const refine::PosePrior& prior,
                                                   const refine::RefineInputs& inputs, const fusion::SequenceResult& online,
                                                   const refine::RefineOptions& options, refine::RefineReport& report,
                                                   bool show_progress) {
  ProgressBar bar("frames", show_progress);
  return refine::refine_sequence(body, prior, inputs, online, options, &report,
                                 [&](int done, int total) { bar.update(done, total); });
}

}  // namespace robustcap::cli
