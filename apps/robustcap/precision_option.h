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
  precision = "fp32";
  app.add_option("--precision", precision,
                 "Weights of every network step: fp32 = the faithful path (the authors' arithmetic, bit for bit "
                 "the reference); bf16 = weights rounded to bfloat16, fp32 sums (half the memory traffic); int8 = "
                 "weights quantised per row, activations per step, integer dot products (a quarter). Quantised "
                 "once at load")
      ->check(CLI::IsMember({"fp32", "bf16", "int8"}))
      ->capture_default_str();
}

// The option's value, already checked by CLI11.
inline nn::Precision precision_of(const std::string& precision) {
  return nn::parse_precision(precision).value_or(nn::Precision::kFp32);
}

// MethodWeights::load, then the networks at `precision` (kept as loaded for fp32).
inline fusion::MethodWeights load_weights(const std::filesystem::path& path, const std::string& precision) {
  const nn::Precision p = precision_of(precision);
  fusion::MethodWeights weights = fusion::MethodWeights::load(path);
  return p == nn::Precision::kFp32 ? weights : weights.with_precision(p);
}

}  // namespace robustcap::cli
