// robustcap take: the takes `serve --record-dir` records, listed and exported (include/robustcap/live/take.h).
#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "command_registry.h"
#include "default_model.h"
#include "origin_option.h"
#include "refine_options.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/io/npy.h"
#include "robustcap/live/take.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

struct ExportArgs {
  std::string take, output, weights, body, origin;
  double from_s = 0, to_s = -1;
  bool quiet = false;
  bool refine = false;
  RefineArgs refine_args;
};

struct ListArgs {
  std::string dir;
};

// The sensor file of a subject: the contract's arrays plus what the take knows about itself.
io::NpzFile sensor_npz(const live::Take& take, const live::TakeSubject& s) {
  io::NpzFile npz = fusion::to_sensor_npz(s.sensors);
  npz.set("t_ns", io::NpyArray::from_i64({static_cast<std::int64_t>(s.t_ns.size())}, s.t_ns));
  const std::int32_t subject = s.subject;
  npz.set("subject", io::NpyArray::from_i32({}, std::span<const std::int32_t>(&subject, 1)));
  const std::string estimator = take.header.live_estimator ? "live" : "paper";
  npz.set("estimator", io::NpyArray::from_string(estimator));
  if (s.has_camera_K) {
    std::array<float, 9> K;
    for (int k = 0; k < 9; ++k) K[k] = s.camera_K(k / 3, k % 3);
    npz.set("cam_K", io::NpyArray::from_f32({3, 3}, K));
    const std::int32_t size[2] = {static_cast<std::int32_t>(std::lround(s.image_size_px[0])),
                                  static_cast<std::int32_t>(std::lround(s.image_size_px[1]))};
    npz.set("image_size", io::NpyArray::from_i32({2}, size));
  }
  if (take.header.calibration)
    npz.set("calibration", io::NpyArray::from_string(live::calibration_to_json(*take.header.calibration).dump()));
  return npz;
}

int run_export(const ExportArgs& a) {
  if (a.to_s >= 0 && a.to_s <= a.from_s)
    throw Error(ErrorKind::kValue, "--to " + std::to_string(a.to_s) + ": expected a time after --from " + std::to_string(a.from_s));
  const live::Recording recording = live::read_recording(a.take);
  const std::string weights_name = fs::path(a.weights).filename().string();
  if (!recording.header.weights.empty() && recording.header.weights != weights_name)
    std::fprintf(stderr, "take export: warning: recorded with weights '%s', replaying with '%s'\n",
                 recording.header.weights.c_str(), weights_name.c_str());
  const fusion::MethodWeights weights = fusion::MethodWeights::load(a.weights);
  const body::BodyModel body = a.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(a.body);
  const refine::RefineOptions refine_options = a.refine ? cli::refine_options(a.refine_args) : refine::RefineOptions{};
  const std::optional<refine::PosePrior> prior = a.refine ? std::optional(refine::load_pose_prior(a.refine_args.prior)) : std::nullopt;
  const live::Take take = live::read_take(recording, weights, body);
  if (take.subjects.empty()) throw Error(ErrorKind::kValue, a.take + ": expected a take with poses, got none");
  if (a.refine && a.refine_args.K.empty()) {  // refused before anything is written
    for (const live::TakeSubject& s : take.subjects) {
      if (!s.has_camera_K)
        throw Error(ErrorKind::kMissing, a.take + ": subject " + std::to_string(s.subject) +
                                             " has no camera intrinsics (its keypoints came on the z = 1 plane); --refine "
                                             "measures them in pixels: pass --K fx,fy,cx,cy");
    }
  }
  fs::create_directories(a.output);
  const std::string name = recording.header.name.empty() ? fs::path(a.take).stem().string() : recording.header.name;
  const int first = static_cast<int>(std::lround(a.from_s * fusion::kNetworkFps));
  const int end = a.to_s < 0 ? INT_MAX : static_cast<int>(std::lround(a.to_s * fusion::kNetworkFps));
  if (!a.quiet)
    std::printf("take export: %s, %zu subject(s)%s\n", name.c_str(), take.subjects.size(),
                take.truncated ? " (the file ends in a partial record: exported up to the last complete one)" : "");
  for (const live::TakeSubject& whole : take.subjects) {
    const live::TakeSubject s = live::cut_take(whole, first, end);
    if (s.live.frames == 0)
      throw Error(ErrorKind::kValue, "--from " + std::to_string(a.from_s) + ": subject " + std::to_string(s.subject) +
                                         " has " + std::to_string(whole.live.frames) + " frames (" +
                                         std::to_string(whole.live.frames / fusion::kNetworkFps) + " s), none in the cut");
    const std::string stem = take.subjects.size() == 1 ? name : name + "-s" + std::to_string(s.subject);
    const fs::path base = fs::path(a.output) / stem;
    // Named as the file it becomes, so that messages (a missing K for --refine) name it.
    io::NpzFile sensor_file(base.string() + ".sensors.npz");
    const io::NpzFile arrays = sensor_npz(take, s);
    for (const auto& [key, array] : arrays.entries()) sensor_file.set(key, array);
    io::write_npz(base.string() + ".sensors.npz", sensor_file);
    fusion::write_result_file(base.string() + ".result.npz", s.live);
    eval::ResultMotionOptions placement;
    placement.origin = output_origin(a.origin);
    if (s.sensors.gravity) placement.camera_gravity = *s.sensors.gravity;
    const motion::Motion m = eval::result_to_motion(s.live, body, placement);
    motion::save_motion(base.string() + ".bvh", m, body);
    motion::save_motion(base.string() + ".amass.npz", m, body);
    std::vector<const char*> written = {".sensors.npz", ".result.npz", ".bvh", ".amass.npz"};
    refine::RefineReport report;
    if (a.refine) {
      // The refined motion beside the live one, placed the same way (its own first frame at the origin).
      const refine::RefineInputs inputs = refine_inputs(a.refine_args, sensor_file, s.sensors);
      const fusion::SequenceResult refined = refine_with_progress(body, *prior, inputs, s.live, refine_options, report, !a.quiet);
      fusion::write_result_file(base.string() + ".refined.result.npz", refined);
      const motion::Motion r = eval::result_to_motion(refined, body, placement);
      motion::save_motion(base.string() + ".refined.bvh", r, body);
      motion::save_motion(base.string() + ".refined.amass.npz", r, body);
      written.insert(written.end(), {".refined.result.npz", ".refined.bvh", ".refined.amass.npz"});
    }
    if (!a.quiet) {
      std::printf("  subject %d: %d frames (%.2f s from %.2f s)%s\n", s.subject, s.live.frames,
                  s.live.frames / fusion::kNetworkFps, std::min(first, whole.live.frames) / fusion::kNetworkFps,
                  s.gravity_changed ? ", gravity changed mid-take: the sensor file holds the first" : "");
      for (const char* ext : written) std::printf("    %s%s\n", base.string().c_str(), ext);
      if (a.refine) std::printf("%s", format_refine_report(report).c_str());
    }
  }
  if (!a.quiet && first == 0 && a.to_s < 0)
    std::printf("run %s.sensors.npz%s reproduces the live poses (.result.npz) bit for bit\n",
                (fs::path(a.output) / name).string().c_str(), take.header.live_estimator ? " --live" : "");
  return 0;
}

std::string sensors_text(const live::TakeSummary& s) {
  std::string t;
  const auto add = [&](const char* part) {
    if (!t.empty()) t += '+';
    t += part;
  };
  if (s.inertial) add("inertial IMUs");
  if (s.camera_frame_imus) add(s.authors_packets ? "authors' packets" : "camera-frame IMUs");
  return t.empty() ? "none" : t;
}

int run_list(const ListArgs& a) {
  if (!fs::is_directory(a.dir)) throw Error(ErrorKind::kIo, a.dir + ": expected a folder of takes (serve --record-dir)");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(a.dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::printf("%-28s %-8s %9s %7s  %-22s %-6s %-10s %s\n", "take", "subjects", "duration", "poses", "sensors", "vision",
              "calibrated", "started (UTC)");
  int readable = 0;
  for (const fs::path& f : files) {
    try {
      const live::TakeSummary s = live::summarize_take(f);
      std::string ids;
      for (int id : s.subjects) {
        if (!ids.empty()) ids += ',';
        ids += std::to_string(id);
      }
      std::printf("%-28s %-8s %8.2fs %7llu  %-22s %-6s %-10s %s%s\n", s.name.c_str(), ids.empty() ? "-" : ids.c_str(),
                  s.duration_s, static_cast<unsigned long long>(s.poses), sensors_text(s).c_str(), s.vision ? "yes" : "no",
                  s.calibrated ? "yes" : "no", s.started_utc.empty() ? "-" : s.started_utc.c_str(),
                  s.truncated ? "  (ends in a partial record)" : "");
      ++readable;
    } catch (const std::exception& e) {
      std::printf("%-28s unreadable: %s\n", f.filename().string().c_str(), e.what());
    }
  }
  std::printf("%d take(s), %zu unreadable file(s) in %s\n", readable, files.size() - readable, a.dir.c_str());
  return 0;
}

const CommandRegistration registration("take", 63, [](CLI::App& app) -> RunFunction {
  app.description("The takes `serve --record-dir` records: list them, export one to files other tools open.");
  app.require_subcommand(1);
  auto e = std::make_shared<ExportArgs>();
  CLI::App* exp = app.add_subcommand(
      "export",
      "Export a take (or any `serve --record` file), per subject: NAME.sensors.npz (the sensor file its estimator ran\n"
      "on: `run` on it gives the live poses bit for bit), NAME.result.npz (the poses the server sent, result-file\n"
      "contract), NAME.bvh and NAME.amass.npz (the motion on the floor at the origin, docs/output-frame.md).\n"
      "The take is replayed with --weights to recover what the estimator saw; other weights than the take's are\n"
      "refused. Several subjects get NAME-sK.* files.");
  exp->add_option("TAKE", e->take, "Recording (.rec) written by serve --record-dir or --record")->required()->check(CLI::ExistingFile);
  exp->add_option("-o,--output", e->output, "Folder to write the files into (created)")->required();
  e->weights = default_model_path();
  exp->add_option("--weights", e->weights, "The weights the server ran (.pt or .safetensors)")->check(CLI::ExistingFile)
      ->capture_default_str();
  exp->add_option("--body", e->body, "The body model the server ran; default: the built-in body")->check(CLI::ExistingFile);
  exp->add_option("--from", e->from_s, "Start of the cut, seconds from the subject's first pose (a cut not at 0 is a new "
                                       "sequence for `run`)")
      ->check(CLI::NonNegativeNumber)->capture_default_str();
  exp->add_option("--to", e->to_s, "End of the cut, seconds (default: the end of the take)");
  add_origin_option(*exp, e->origin);
  exp->add_flag("--refine", e->refine,
                "Also refine each subject offline (spec 8, docs/refinement.md): NAME.refined.result.npz, "
                "NAME.refined.bvh and NAME.refined.amass.npz beside the live files (needs the camera's K: the take's, or --K)");
  add_refine_options(*exp, e->refine_args);
  exp->add_flag("-q,--quiet", e->quiet, "No summary");
  auto l = std::make_shared<ListArgs>();
  CLI::App* list = app.add_subcommand(
      "list",
      "List the takes in a folder: name, subjects, duration, poses, the sensors that streamed, whether vision\n"
      "(keypoints with a confidence) was present, whether a calibration was in use, and when it started. A file\n"
      "that is not a take is listed as unreadable with the reason.");
  list->add_option("DIR", l->dir, "Folder of takes (serve --record-dir)")->required();
  return [exp, list, e, l] { return exp->parsed() ? run_export(*e) : run_list(*l); };
});

}  // namespace
}  // namespace robustcap::cli
