// The offline refinement (spec §8, refine/refinement.h) on a 10 s (600-frame) procedural walk seen
// by a framing camera, refining the bundled model's online result with the shipped pose prior and
// the default options (two stages per 60-frame window). Target: at most 10 ms per frame on the
// 2-core development machine (`threads:2`). Baselines of the same run, per frame: the online pass
// (BM_OnlinePass) and one evaluation of the whole objective (BM_EvaluateObjective), so the solve
// reads as "so many online passes / objective evaluations".
#include <benchmark/benchmark.h>

#include <random>

#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/refine/refinement.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace {

using namespace robustcap;

constexpr int kFrames = 600;

struct Scene {
  body::BodyModel body = body::BodyModel::default_body();
  fusion::MethodWeights weights = fusion::MethodWeights::load(ROBUSTCAP_TEST_DATA_DIR "/../../models/default.safetensors");
  refine::PosePrior prior = refine::load_pose_prior(ROBUSTCAP_TEST_DATA_DIR "/../../models/pose_prior.npz");
  fusion::SensorRecording recording;
  fusion::SequenceResult online;
  refine::RefineInputs inputs;

  Scene() {
    synth::WalkOptions walk;
    walk.frames = kFrames;
    const motion::Motion motion = synth::make_walking_motion(walk);
    synth::PosedSequence posed;
    synth::pose_sequence(body, motion, posed);
    const synth::Camera camera = synth::framing_camera(posed.joints, motion.local_rotations[0]);
    std::mt19937_64 rng(1);
    synth::SensorSequence sensors;
    synth::synthesize_sensors(body, motion, camera, {}, nullptr, {}, rng, sensors);
    recording = fusion::read_sensor_recording(synth::to_sensor_npz(sensors));
    fusion::EstimatorOptions options;
    if (recording.gravity) options.camera_gravity = *recording.gravity;
    fusion::Estimator estimator(weights, body, options);
    fusion::run_sequence(estimator, recording, online);
    inputs.source = "walk";
    inputs.frames = recording.frames;
    inputs.kp2d = recording.kp2d;
    inputs.imu_ori = recording.imu_ori;
    inputs.K = camera.K.cast<double>();
  }
};

const Scene& scene() {
  static const Scene s;
  return s;
}

void BM_Refine(benchmark::State& state) {
  const Scene& s = scene();
  refine::RefineOptions options;
  options.threads = static_cast<int>(state.range(0));
  refine::RefineReport report;
  double seconds = 0;
  for (auto _ : state) {
    fusion::SequenceResult refined = refine::refine_sequence(s.body, s.prior, s.inputs, s.online, options, &report);
    benchmark::DoNotOptimize(refined.pose.data());
    seconds += report.seconds;
  }
  state.SetItemsProcessed(state.iterations() * kFrames);
  state.counters["ms_per_frame"] = 1e3 * seconds / (static_cast<double>(state.iterations()) * kFrames);
  state.counters["reproj_px_before"] = report.reprojection_px_before;
  state.counters["reproj_px_after"] = report.reprojection_px_after;
}
BENCHMARK(BM_Refine)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_OnlinePass(benchmark::State& state) {
  const Scene& s = scene();
  fusion::EstimatorOptions options;
  if (s.recording.gravity) options.camera_gravity = *s.recording.gravity;
  fusion::Estimator estimator(s.weights, s.body, options);
  fusion::SequenceResult out;
  for (auto _ : state) {
    fusion::run_sequence(estimator, s.recording, out);
    benchmark::DoNotOptimize(out.pose.data());
  }
  state.SetItemsProcessed(state.iterations() * kFrames);
}
BENCHMARK(BM_OnlinePass)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_EvaluateObjective(benchmark::State& state) {
  const Scene& s = scene();
  for (auto _ : state) {
    const refine::TermCosts costs = refine::evaluate_terms(s.body, s.prior, s.inputs, s.online, s.online);
    benchmark::DoNotOptimize(costs.value.data());
  }
  state.SetItemsProcessed(state.iterations() * kFrames);
}
BENCHMARK(BM_EvaluateObjective)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
