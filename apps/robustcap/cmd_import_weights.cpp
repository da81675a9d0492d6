// robustcap import-weights: the authors' .pt checkpoint -> .safetensors, validated against spec §3.5.
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::cli {
namespace {

struct ImportArgs {
  std::string input;
  std::string output;
  std::string precision = "fp32";
};

// The matrices a network step reads (nn::RecurrentNet::with_precision converts exactly these):
// linear1, the LSTM layers' W_ih and W_hh, linear2; not the biases, not init_net.
bool is_step_matrix(const std::string& name) {
  const auto ends_with = [&](std::string_view tail) {
    return name.size() >= tail.size() && name.compare(name.size() - tail.size(), tail.size(), tail) == 0;
  };
  return ends_with(".linear1.weight") || ends_with(".linear2.weight") || name.find(".rnn.weight_") != std::string::npos;
}

int run(const ImportArgs& args) {
  if (std::filesystem::path(args.output).extension() != ".safetensors")
    throw Error(ErrorKind::kUsage, "import-weights: -o " + args.output + ": expected a name ending in .safetensors");
  const io::TensorMap tensors = io::read_torch_state_dict(args.input);
  // Validates names and shapes and lists every problem; the loaded nets also give the widths.
  const fusion::MethodWeights weights = fusion::MethodWeights::from_tensors(tensors, args.input);
  // The authors' checkpoint is the paper's 60 fps and velocity scale 3, the runtime's values.
  std::map<std::string, std::string> metadata = fusion::method_metadata();
  metadata["source"] = std::filesystem::path(args.input).filename().string();
  metadata["format"] = "robustcap method weights (spec 3.5 state-dict names)";
  std::string widths;
  for (int i = 0; i < fusion::kNumNets; ++i) {
    const auto n = static_cast<fusion::Net>(i);
    const std::string name(fusion::net_name(n));
    metadata["width_" + name] = std::to_string(weights.width(n));
    widths += (i ? ", " : "") + name + "=" + std::to_string(weights.width(n));
  }
  metadata["parameters"] = std::to_string(weights.parameter_count());
  std::set<std::string> bf16;
  if (args.precision == "bf16") {
    for (const auto& [name, tensor] : tensors)
      if (is_step_matrix(name)) bf16.insert(name);
    metadata[std::string(fusion::kPrecisionMetadataKey)] = "bf16";
  }
  io::write_safetensors(args.output, tensors, metadata, bf16);
  std::printf("import-weights: %zu tensors, %lld parameters (%s), %s%s -> %s\n", tensors.size(),
              static_cast<long long>(weights.parameter_count()), widths.c_str(), args.precision.c_str(),
              bf16.empty() ? "" : (" (" + std::to_string(bf16.size()) + " step matrices as BF16)").c_str(),
              args.output.c_str());
  return 0;
}

const CommandRegistration registration("import-weights", 25, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<ImportArgs>();
  app.description(
      "Convert the authors' PyTorch checkpoint (best_weights.pt) to .safetensors, checking every tensor\n"
      "name and shape against spec 3.5 (widths read from the shapes). Metadata: source, width_rnnK, parameters, robustcap.fps and\n"
      "robustcap.velocity_scale (the paper's 60 and 3, checked when the file is loaded), and with --precision bf16\n"
      "robustcap.precision.");
  app.add_option("input", args->input, "The authors' .pt state dict")->required()->check(CLI::ExistingFile);
  app.add_option("-o,--output", args->output, "Output .safetensors file")->required();
  app.add_option("--precision", args->precision,
                 "fp32 = every tensor as F32 (the checkpoint as is); bf16 = the step matrices (linear1, the LSTM "
                 "weights, linear2) stored as BF16, rounded to nearest even, biases and init_net F32: half the "
                 "file, runs as `--precision bf16` by default and gives its bits. int8 is not stored: it is "
                 "quantised at load from fp32 or bf16 weights (`run --precision int8`)")
      ->check(CLI::IsMember({"fp32", "bf16"}))
      ->capture_default_str();
  return [args] { return run(*args); };
});

}  // namespace
}  // namespace robustcap::cli
