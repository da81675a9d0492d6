// robustcap import-weights: the authors' .pt checkpoint -> .safetensors, validated against spec §3.5.
#include <cstdio>
#include <filesystem>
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
};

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
  io::write_safetensors(args.output, tensors, metadata);
  std::printf("import-weights: %zu tensors, %lld parameters (%s) -> %s\n", tensors.size(),
              static_cast<long long>(weights.parameter_count()), widths.c_str(), args.output.c_str());
  return 0;
}

const CommandRegistration registration("import-weights", 25, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<ImportArgs>();
  app.description(
      "Convert the authors' PyTorch checkpoint (best_weights.pt) to .safetensors, checking every tensor\n"
      "name and shape against spec 3.5 (widths read from the shapes). Metadata: source, width_rnnK, parameters, robustcap.fps and\n"
      "robustcap.velocity_scale (the paper's 60 and 3, checked when the file is loaded).");
  app.add_option("input", args->input, "The authors' .pt state dict")->required()->check(CLI::ExistingFile);
  app.add_option("-o,--output", args->output, "Output .safetensors file")->required();
  return [args] { return run(*args); };
});

}  // namespace
}  // namespace robustcap::cli
