// Sensor synthesis throughput: a 10 s (600-frame) procedural walk through FK, virtual IMUs, camera
// projection, the heavy failure preset and Eq. 2 noise. Floor: well above real time (>= 600 frames
// in under 100 ms, i.e. > 100x real time) so dataset builds are bound by file reading.
#include <benchmark/benchmark.h>

#include <random>

#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace {

using namespace robustcap;

void BM_SynthesizeSensors(benchmark::State& state) {
  const body::BodyModel model = body::BodyModel::default_body();
  synth::WalkOptions walk;
  walk.frames = static_cast<int>(state.range(0));
  const motion::Motion motion = synth::make_walking_motion(walk);
  synth::PosedSequence posed;
  synth::pose_sequence(model, motion, posed);
  std::mt19937_64 rng(1);
  const synth::Camera camera = synth::random_camera({}, posed.joints, posed.joints[0], rng);
  const auto episodes = synth::preset_failure_episodes("heavy", walk.frames, walk.fps, rng);
  synth::SensorSequence out;
  for (auto _ : state) {
    synth::synthesize_sensors(model, motion, camera, episodes, nullptr, {}, rng, out);
    benchmark::DoNotOptimize(out.kp2d.data());
  }
  state.SetItemsProcessed(state.iterations() * walk.frames);  // frames per second
}
BENCHMARK(BM_SynthesizeSensors)->Arg(600)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
