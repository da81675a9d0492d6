#pragma once
// Self-registering subcommands for the one `robustcap` CLI.
//
// Each cmd_<name>.cpp defines a static `CommandRegistration` that adds its subcommand to the app
// and returns the function that runs it. A run function throws robustcap::Error for bad input;
// main() prints it as one line and exits with code 2.
#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace robustcap::cli {

using RunFunction = std::function<int()>;
// Adds the subcommand (options bound to state captured by the returned RunFunction).
using SetupFunction = std::function<RunFunction(CLI::App& app)>;

struct Command {
  std::string name;
  int order;  // position in `robustcap --help`
  SetupFunction setup;
};

std::vector<Command>& command_registry();

struct CommandRegistration {
  CommandRegistration(std::string name, int order, SetupFunction setup) {
    command_registry().push_back({std::move(name), order, std::move(setup)});
  }
};

}  // namespace robustcap::cli
