#pragma once
// Runs the robustcap CLI (ROBUSTCAP_CLI) and other shell commands from the CLI tests: with stdout
// and stderr together (run_cli, run_command) or apart (run_cli_split, run_command_split), and the
// exit code (-1 when the command did not exit normally). Also what the tests around those runs
// share: reading a file whole, a fresh directory per test (TestDir), and whether the headless
// Chromium checks in tests/web can run here.
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

namespace robustcap::testing {

struct CliResult {
  int exit_code = -1;
  std::string output;  // stdout, and stderr where the command sends it there (run_cli does)
};

// What a command wrote to stdout and to stderr, apart: for the checks that want, say, exactly one
// error line on stderr whatever stdout says.
struct SplitResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

// The whole file (empty when it cannot be read).
inline std::string slurp(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

// Runs the shell command `command` and reads its stdout; `on_line`, when given, sees each line as
// it arrives (a line longer than 4095 characters in pieces), so a test can act on what the command
// has printed so far while it still runs.
inline CliResult run_command(const std::string& command,
                             const std::function<void(const std::string& line)>& on_line = {}) {
  CliResult result;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  while (std::fgets(buffer, sizeof buffer, pipe) != nullptr) {
    result.output += buffer;
    if (on_line) on_line(buffer);
  }
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

// `robustcap ARGS`, stdout and stderr together.
inline CliResult run_cli(const std::string& args) {
  return run_command(std::string("\"") + ROBUSTCAP_CLI + "\" " + args + " 2>&1");
}

// Runs the shell command `command` with stdout in DIR/stdout.txt and stderr in DIR/stderr.txt, and
// reads both back once it has finished.
inline SplitResult run_command_split(const std::string& command, const std::filesystem::path& dir) {
  const std::filesystem::path out = dir / "stdout.txt", err = dir / "stderr.txt";
  const int status = std::system((command + " >\"" + out.string() + "\" 2>\"" + err.string() + "\"").c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(out), slurp(err)};
}

// `robustcap ARGS`, stdout and stderr apart (in files under `dir`, see run_command_split).
inline SplitResult run_cli_split(const std::string& args, const std::filesystem::path& dir) {
  return run_command_split(std::string("\"") + ROBUSTCAP_CLI + "\" " + args, dir);
}

inline bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// A fresh directory for the running test, TMP/PREFIX_PID_TEST (the pid keeps two runs of the same
// test apart), removed with everything in it when the fixture that holds it is destroyed. As a
// fixture member it is made before SetUp and removed after TearDown and after the members declared
// below it (a server process writing into it, say) are gone.
class TestDir {
 public:
  explicit TestDir(const std::string& prefix)
      : path_(std::filesystem::temp_directory_path() /
              (prefix + "_" + std::to_string(::getpid()) + "_" +
               ::testing::UnitTest::GetInstance()->current_test_info()->name())) {
    std::filesystem::create_directories(path_);
  }
  ~TestDir() { std::filesystem::remove_all(path_); }
  TestDir(const TestDir&) = delete;
  TestDir& operator=(const TestDir&) = delete;

  operator const std::filesystem::path&() const { return path_; }
  std::filesystem::path operator/(const std::filesystem::path& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// The headless Chromium checks (tests/web/*.mjs) need node, /usr/bin/chromium and playwright-core
// in web/node_modules; without them a test that runs one is skipped with kNeedsBrowser.
inline bool have_browser() {
  const std::filesystem::path source = ROBUSTCAP_SOURCE_DIR;
  return std::system("command -v node >/dev/null 2>&1") == 0 && std::filesystem::exists("/usr/bin/chromium") &&
         std::filesystem::exists(source / "web" / "node_modules" / "playwright-core");
}
inline constexpr const char* kNeedsBrowser = "needs node, /usr/bin/chromium and web/node_modules (scripts/setup.sh)";

// The path of the check tests/web/NAME.
inline std::filesystem::path web_check(const std::string& name) {
  return std::filesystem::path(ROBUSTCAP_SOURCE_DIR) / "tests" / "web" / name;
}

// A BVH clip played forwards, backwards, forwards ... `copies` times, written as one longer BVH to
// `out` (a longer live stream from the short committed clip); returns `out`.
inline std::filesystem::path repeated_bvh(const std::filesystem::path& clip, const std::filesystem::path& out, int copies) {
  std::ifstream in(clip);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  std::size_t frames_line = 0;
  while (frames_line < lines.size() && lines[frames_line].rfind("Frames:", 0) != 0) ++frames_line;
  const std::size_t first = frames_line + 2;  // after "Frame Time:"
  std::vector<std::string> data;
  for (std::size_t k = first; k < lines.size(); ++k)
    if (!lines[k].empty()) data.push_back(lines[k]);
  std::ofstream o(out);
  for (std::size_t k = 0; k < frames_line; ++k) o << lines[k] << "\n";
  o << "Frames: " << data.size() * static_cast<std::size_t>(copies) << "\n" << lines[frames_line + 1] << "\n";
  for (int c = 0; c < copies; ++c)
    for (std::size_t k = 0; k < data.size(); ++k) o << data[c % 2 ? data.size() - 1 - k : k] << "\n";
  return out;
}

}  // namespace robustcap::testing
