// robustcap prior fit: the refinement's pose prior (refine/pose_prior.h) from motion files.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "command_registry.h"
#include "motion_files.h"
#include "progress_bar.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/math/rotation.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/refine/pose_prior.h"
#include "robustcap/synth/mirror.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

struct PriorFitArgs {
  std::string input;
  std::string output;
  std::string exclude;
  double sample_hz = 15.0;
  bool mirror = false;
  refine::PriorFitOptions fit;
  bool quiet = false;
};

// Axis-angles of joints 1-23 of every frame `step_s` apart, appended to `samples`.
void append_samples(const motion::Motion& motion, double sample_hz, std::vector<double>& samples) {
  const double step = std::max(1.0, motion.fps / sample_hz);
  for (double f = 0; f < motion.frames(); f += step) {
    const math::Mat3f* local = motion.frame_rotations(static_cast<int>(f));
    for (int j = 1; j < body::kNumJoints; ++j) {
      const math::Vec3d aa = math::matrix_to_axis_angle(local[j].cast<double>().eval());
      samples.insert(samples.end(), {aa.x(), aa.y(), aa.z()});
    }
  }
}

int run_fit(const PriorFitArgs& args) {
  if (!(args.sample_hz > 0)) throw Error(ErrorKind::kUsage, "--sample-hz: expected > 0, got " + std::to_string(args.sample_hz));
  args.fit.validate();
  int excluded = 0;
  const std::vector<fs::path> files = list_motion_files(args.input, args.exclude, &excluded);
  const body::BodyModel body = body::BodyModel::default_body();
  std::vector<double> samples;
  std::vector<std::string> skipped;
  ProgressBar reading("files", !args.quiet);
  for (std::size_t i = 0; i < files.size(); ++i) {
    try {
      const motion::Motion motion = motion::load_motion(files[i], body);
      append_samples(motion, args.sample_hz, samples);
      if (args.mirror) append_samples(synth::mirror_motion(motion), args.sample_hz, samples);
    } catch (const Error& e) {
      skipped.push_back(e.what());
    }
    reading.update(static_cast<int>(i + 1), static_cast<int>(files.size()));
  }
  const std::size_t poses = samples.size() / refine::kPriorDims;
  if (!args.quiet) {
    std::fprintf(stderr, "prior: %zu poses from %zu of %zu files (%d excluded) at %.0f Hz%s\n", poses,
                 files.size() - skipped.size(), files.size(), excluded, args.sample_hz, args.mirror ? ", mirrored too" : "");
    for (const auto& s : skipped) std::fprintf(stderr, "prior: skipped %s\n", s.c_str());
  }
  refine::PriorFitReport report;
  ProgressBar em("EM iterations", !args.quiet);
  const refine::PosePrior prior = refine::fit_pose_prior(samples, args.fit, &report, [&](int it, int max, double ll) {
    char extra[64];
    std::snprintf(extra, sizeof extra, "log-likelihood %.3f", ll);
    em.update(it, max, extra);
  });
  em.update(args.fit.max_iterations, args.fit.max_iterations);
  io::NpzFile npz = prior.to_npz(args.output);
  npz.set("samples", io::NpyArray::scalar_f64(static_cast<double>(report.samples)));
  npz.set("log_likelihood", io::NpyArray::scalar_f64(report.log_likelihood));
  npz.set("fitted_from", io::NpyArray::from_string(fs::path(args.input).filename().string() +
                                                   (args.exclude.empty() ? "" : " excluding " + args.exclude)));
  io::write_npz(args.output, npz);
  if (!args.quiet) {
    std::printf("prior: %d components fitted to %d poses in %d EM iterations (mean log-likelihood %.3f) -> %s\n",
                prior.components(), report.samples, report.iterations, report.log_likelihood, args.output.c_str());
  }
  return 0;
}

const CommandRegistration registration("prior", 75, [](CLI::App& app) -> RunFunction {
  app.description("The refinement's pose prior (docs/refinement.md).");
  app.require_subcommand(1);
  CLI::App* fit = app.add_subcommand(
      "fit",
      "Fit a Gaussian mixture over the 69 axis-angle components of joints 1-23 (full covariances, EM from a\n"
      "k-means++ start) on the poses of a folder tree of motion files (BVH, ASF/AMC, AMASS .npz), retargeted to\n"
      "the built-in body, and write it as .npz (means [M,69], covars [M,69,69], weights [M]: the layout of\n"
      "SMPLify's gmm_08.pkl). models/pose_prior.npz is this command over the CMU corpus without the test set.");
  auto args = std::make_shared<PriorFitArgs>();
  fit->add_option("DIR", args->input, "folder searched recursively for motion files")->required();
  fit->add_option("-o,--output", args->output, "prior file (.npz) to write")->required();
  fit->add_option("--exclude", args->exclude,
                  "motions to leave out, comma-separated file-stem patterns (e.g. the test set '02_*,13_*')");
  fit->add_option("--components", args->fit.components, "mixture components")->check(CLI::PositiveNumber)->capture_default_str();
  fit->add_option("--sample-hz", args->sample_hz, "poses taken per second of motion")->capture_default_str();
  fit->add_flag("--mirror", args->mirror, "also take every motion mirrored left-right (a symmetric prior)");
  fit->add_option("--iterations", args->fit.max_iterations, "most EM iterations")->check(CLI::PositiveNumber)->capture_default_str();
  fit->add_option("--regularization", args->fit.regularization, "added to every covariance diagonal, rad^2")
      ->capture_default_str();
  fit->add_option("--seed", args->fit.seed, "seed of the k-means++ start")->capture_default_str();
  fit->add_flag("-q,--quiet", args->quiet, "no progress or summary");
  return [args] { return run_fit(*args); };
});

}  // namespace
}  // namespace robustcap::cli
