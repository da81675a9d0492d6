#include "command_registry.h"

namespace robustcap::cli {

std::vector<Command>& command_registry() {
  static std::vector<Command> commands;
  return commands;
}

}  // namespace robustcap::cli
