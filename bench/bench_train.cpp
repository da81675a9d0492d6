// Trainer throughput: frames per second of one training step (forward, backward, clipping, Adam)
// per network, at the widths and batch size of the default-model recipe (scripts/train_default_model.sh)
// and, for comparison, at the previous recipe's (width 64, batch 16). Built only with libtorch.
//
//   build/bench/bench_train --benchmark_counters_tabular=true
//
// BM_TrainStep/<net>/<config>/<batch>/<threads>/<bf16>: `frames_per_s` is chunk frames (200 per
// chunk) trained per second of wall time.
#include <benchmark/benchmark.h>

#include "robustcap/train/recipe.h"
#include "robustcap/train/trainer.h"

namespace {

using robustcap::train::Net;

void BM_TrainStep(benchmark::State& state) {
  const auto net = static_cast<Net>(state.range(0));
  const auto config = state.range(1) ? robustcap::train::Config::kCpu : robustcap::train::Config::kSmall;
  const robustcap::train::NetRecipe recipe = robustcap::train::make_recipe(net, config);
  const int batch = static_cast<int>(state.range(2));
  const int threads = static_cast<int>(state.range(3));
  const auto precision = state.range(4) ? robustcap::train::Precision::kBFloat16 : robustcap::train::Precision::kFloat32;
  if (precision == robustcap::train::Precision::kBFloat16 && !robustcap::train::cpu_has_bf16()) {
    state.SkipWithError("this CPU has no AVX-512 BF16: the bf16 path would be emulated");
    return;
  }
  robustcap::train::TrainingStepper stepper(recipe, batch, 200, threads, precision);
  stepper.step();  // first-call allocations
  for (auto _ : state) benchmark::DoNotOptimize(stepper.step());
  state.SetLabel(std::string(robustcap::train::net_prefix(net)) + " " + std::to_string(recipe.hidden_size) + " wide " +
                 (state.range(4) ? "bf16" : "fp32"));
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(stepper.frames_per_step()), benchmark::Counter::kIsIterationInvariantRate);
}

// Args: net, config (1 = cpu, the default model's; 0 = small, the previous default's), batch,
// threads, bf16. The default recipe with bf16 (where the CPU has it), the same in float32 (the
// trainer before bf16), with one thread, and the previous recipe (64 wide, batch 16, float32).
void Arguments(benchmark::internal::Benchmark* b) {
  const Net nets[] = {Net::kRnn2, Net::kRnn3, Net::kRnn4, Net::kRnn6, Net::kRnn7, Net::kRnn8};
  for (Net net : nets) b->Args({static_cast<int>(net), 1, 64, 2, 1});
  for (Net net : nets) b->Args({static_cast<int>(net), 1, 64, 2, 0});
  for (Net net : nets) b->Args({static_cast<int>(net), 1, 64, 1, 1});
  for (Net net : nets) b->Args({static_cast<int>(net), 0, 16, 2, 0});
}

BENCHMARK(BM_TrainStep)->Apply(Arguments)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
