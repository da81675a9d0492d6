#pragma once
// Where the bundled files are: the default model (models/README.md), what `demo`, `run`, `serve`,
// `take export` and `benchmark` load when no --weights is given, and the demo's clips (data/cmu).
// Found without the working directory: $ROBUSTCAP_DATA_DIR when set; else an installed tree's
// share/robustcap beside the binary (PREFIX/bin/robustcap -> PREFIX/share/robustcap, what
// `cmake --install` lays out); else the source tree the binary was built from.
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

namespace robustcap::cli {

inline constexpr const char* kDefaultModel = "models/default.safetensors";

inline std::filesystem::path data_root() {
  if (const char* dir = std::getenv("ROBUSTCAP_DATA_DIR"); dir && *dir) return dir;
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const std::filesystem::path installed = exe.parent_path().parent_path() / "share" / "robustcap";
    if (std::filesystem::is_regular_file(installed / kDefaultModel, ec)) return installed;
  }
  return ROBUSTCAP_SOURCE_DIR;
}

inline std::string default_model_path() { return (data_root() / kDefaultModel).string(); }

}  // namespace robustcap::cli
