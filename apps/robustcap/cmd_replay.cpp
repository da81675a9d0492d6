// robustcap replay: re-runs a recording of `robustcap serve` and checks its poses bit for bit.
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"
#include "robustcap/live/recording.h"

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
  std::vector<float> pose, tran, subject;
  const live::ReplayReport r = live::replay(rec, weights, body, [&](const live::PoseFrame& f, const live::LiveEngine&) {
    for (const auto& R : f.local_rotations)
      for (int k = 0; k < 9; ++k) pose.push_back(R(k / 3, k % 3));
    for (int d = 0; d < 3; ++d) tran.push_back(f.p_camera_root[d]);
    subject.push_back(f.subject);
  });
  if (!a.output.empty()) {
    const std::int64_t T = static_cast<std::int64_t>(subject.size());
    io::NpzFile out(a.output);
    out.set("pose", io::NpyArray::from_f32({T, 24, 3, 3}, pose));
    out.set("tran", io::NpyArray::from_f32({T, 3}, tran));
    out.set("subject", io::NpyArray::from_f32({T}, subject));
    io::write_npz(a.output, out);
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
  app.add_option("-o,--output", a->output, "Also write the replayed poses (.npz: pose, tran, subject)");
  return [a] { return run_replay(*a); };
});

}  // namespace
}  // namespace robustcap::cli
