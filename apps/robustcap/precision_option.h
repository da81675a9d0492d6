#pragma once
// `--precision fp32|bf16|int8`: the arithmetic of the networks' weights (docs/performance.md,
// "bf16 and int8 paths"). One definition so that run, serve, eval, demo and benchmark explain and
// parse it alike, and load the weights the same way.
#include <CLI/CLI.hpp>

#include <filesystem>
#include <string>

#include "robustcap/fusion/method_weights.h"
#include "robustcap/nn/precision.h"

namespace robustcap::cli {

inline void add_precision_option(CLI::App& app, std::string& precision) {
  precision.clear();
  app.add_option("--precision", precision,
                 "Weights of every network step: fp32 = the faithful path (the authors' arithmetic, bit for bit "
                 "the reference); bf16 = weights rounded to bfloat16, fp32 sums (half the memory traffic); int8 = "
                 "LSTM weights quantised per row, their inputs per step, integer dot products, the input and output "
                 "layers in bf16 (about a quarter). Converted "
                 "once at load. Default: fp32, or bf16 for a file saved by `import-weights --precision bf16`")
      ->check(CLI::IsMember({"fp32", "bf16", "int8"}));
}

// MethodWeights::load, then the networks at `precision` ("" = the precision the file was saved
// in, fp32 for most files).
inline fusion::MethodWeights load_weights(const std::filesystem::path& path, const std::string& precision) {
  const fusion::MethodWeights weights = fusion::MethodWeights::load(path);
  const nn::Precision p = nn::parse_precision(precision).value_or(weights.stored_precision());
  return weights.with_precision(p);
}

// "fp32", "bf16" or "int8": what the networks of `weights` run at (for messages).
inline std::string precision_name(const fusion::MethodWeights& weights) {
  return std::string(nn::to_string(weights.precision()));
}

}  // namespace robustcap::cli
