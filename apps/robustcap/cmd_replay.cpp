// robustcap replay: re-runs a recording of `robustcap serve` and checks its poses bit for bit.
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/live/recording.h"
#include "robustcap/live/take.h"

namespace robustcap::cli {
namespace {

struct ReplayArgs {
  std::string recording, weights, body, output;
};

int run_replay(const ReplayArgs& a) {
  const live::Recording rec = live::read_recording(a.recording);
  const std::string name = std::filesystem::path(a.weights).filename().string();
  if (!rec.header.weights.empty() && rec.header.weights != name)
    std::fprintf(stderr, "replay: warning: recorded with weights '%s', replaying with '%s'\n", rec.header.weights.c_str(),
                 name.c_str());
  const fusion::MethodWeights weights = fusion::MethodWeights::load(a.weights);
  const body::BodyModel body = a.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(a.body);
  // The replayed poses per subject, as result files (the result-file contract).
  std::map<int, fusion::SequenceResult> results;
  const fusion::EstimatorOptions thresholds =
      rec.header.live_estimator ? fusion::EstimatorOptions::live_values() : fusion::EstimatorOptions{};
  const live::ReplayReport r = live::replay(rec, weights, body, [&](const live::PoseFrame& f, const live::LiveEngine&) {
    live::append_pose(f, results[f.subject], thresholds);
  });
  if (!a.output.empty()) {
    const std::filesystem::path out(a.output);
    for (const auto& [subject, result] : results) {
      // One subject: the file asked for; several: NAME-sK.npz beside it.
      const std::filesystem::path file =
          results.size() == 1 ? out
                              : out.parent_path() / (out.stem().string() + "-s" + std::to_string(subject) + out.extension().string());
      fusion::write_result_file(file, result);
      std::printf("replay: subject %d: %d poses -> %s\n", subject, result.frames, file.string().c_str());
    }
  }
  std::printf("replay: %llu inputs, %llu recorded poses, %llu replayed%s: %s\n", static_cast<unsigned long long>(r.inputs),
              static_cast<unsigned long long>(r.recorded_outputs), static_cast<unsigned long long>(r.replayed_outputs),
              rec.truncated_tail ? " (last record cut short)" : "",
              r.bit_exact() ? "bit-exact" : ("DIFFERENT (" + std::to_string(r.mismatches) + " poses, first at " +
                                             std::to_string(r.first_mismatch) + ")").c_str());
  return r.bit_exact() ? 0 : 1;
}

const CommandRegistration registration("replay", 62, [](CLI::App& app) -> RunFunction {
  auto a = std::make_shared<ReplayArgs>();
  app.description(
      "Replay a `robustcap serve --record` file: feed its inputs through a fresh engine and compare every pose\n"
      "with the recorded one byte for byte. Exit 0 when bit-exact, 1 when not, 2 for bad input.");
  app.add_option("FILE", a->recording, "Recording written by serve --record")->required()->check(CLI::ExistingFile);
  app.add_option("--weights", a->weights, "The weights the server ran (.pt or .safetensors)")->required()->check(CLI::ExistingFile);
  app.add_option("--body", a->body, "The body model the server ran; default: the built-in body")->check(CLI::ExistingFile);
  app.add_option("-o,--output", a->output,
                 "Also write the replayed poses as a result file (pose, tran, confidence, contact: what run writes "
                 "and eval, convert read); several subjects: NAME-sK.npz each. `take export` writes more");
  return [a] { return run_replay(*a); };
});

}  // namespace
}  // namespace robustcap::cli
