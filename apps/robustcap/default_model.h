#pragma once
// The bundled default model (models/README.md): what `demo`, `run`, `serve` and `benchmark` load
// when no --weights is given. Found in the source tree, so the commands work from any directory.
#include <filesystem>
#include <string>

namespace robustcap::cli {

inline constexpr const char* kDefaultModel = "models/default.safetensors";

// ROBUSTCAP_SOURCE_DIR/models/default.safetensors.
inline std::string default_model_path() {
  return (std::filesystem::path(ROBUSTCAP_SOURCE_DIR) / kDefaultModel).string();
}

}  // namespace robustcap::cli
