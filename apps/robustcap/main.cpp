// robustcap: one CLI over the library. Subcommands register themselves (command_registry.h).
#include <algorithm>
#include <cstdio>
#include <exception>
#include <map>

#include "command_registry.h"
#include "robustcap/base/error.h"

int main(int argc, char** argv) {
  using namespace robustcap;
  CLI::App app{
      "robustcap: real-time full-body motion capture from six IMUs and one camera\n"
      "(Pan et al., SIGGRAPH Asia 2023). Run `robustcap COMMAND --help` for each command."};
  app.require_subcommand(1);
  app.set_version_flag("--version", "robustcap 0.1.0");

  auto commands = cli::command_registry();
  std::sort(commands.begin(), commands.end(),
            [](const auto& a, const auto& b) { return a.order < b.order; });
  std::map<CLI::App*, cli::RunFunction> runners;
  for (const auto& command : commands) {
    CLI::App* sub = app.add_subcommand(command.name);
    runners[sub] = command.setup(*sub);
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }

  try {
    for (auto& [sub, run] : runners) {
      if (sub->parsed()) return run();
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "robustcap: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "robustcap: internal error: %s\n", e.what());
    return 1;
  }
  return 0;
}
