// `robustcap train` runs the trainer, which lives in its own executable (`robustcap-train`, beside
// this one) so that the runtime CLI never loads libtorch: `run`, `serve` and `demo` start fast and
// carry none of its threads or thread-local storage.
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/error.h"

namespace robustcap::cli {
namespace {

std::filesystem::path trainer_path() {
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error(ErrorKind::kIo, "cannot locate the robustcap executable: " + ec.message());
  return self.parent_path() / "robustcap-train";
}

const CommandRegistration kTrain{"train", 60, [](CLI::App& app) -> RunFunction {
  app.description(
      "Train the method's six networks with libtorch (runs robustcap-train; `robustcap train --help` "
      "lists its options).");
  // Everything after `train`, --help included, belongs to the trainer.
  app.set_help_flag();
  app.allow_extras();
  app.prefix_command();
  return [&app]() -> int {
    const std::filesystem::path trainer = trainer_path();
    if (!std::filesystem::exists(trainer)) {
      throw Error(ErrorKind::kUnsupported,
                  trainer.string() + " is missing: this build has no trainer (libtorch was not found; run "
                                     "scripts/setup.sh)");
    }
    std::vector<std::string> args = {"robustcap", "train"};
    for (const std::string& extra : app.remaining()) args.push_back(extra);
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(trainer.c_str(), argv.data());
    throw Error(ErrorKind::kIo, "cannot run " + trainer.string() + ": " + std::strerror(errno));
  };
}};

}  // namespace
}  // namespace robustcap::cli
