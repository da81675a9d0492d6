#pragma once
// Runs the robustcap CLI (ROBUSTCAP_CLI) from a test: `robustcap ARGS` with stdout and stderr
// captured together, and its exit code (-1 when it did not exit normally).
#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace robustcap::testing {

struct CliResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

inline CliResult run_cli(const std::string& args) {
  const std::string command = std::string("\"") + ROBUSTCAP_CLI + "\" " + args + " 2>&1";
  CliResult result;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  while (std::fgets(buffer, sizeof buffer, pipe) != nullptr) result.output += buffer;
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

inline bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

}  // namespace robustcap::testing
