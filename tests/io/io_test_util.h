#pragma once
// Shared helpers of the io tests: fixture paths, per-test scratch directories, error matching and
// running the system Python (for "NumPy / PyTorch reads what we wrote" checks).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::io::testing {

inline std::filesystem::path data_path(const std::string& relative) {
  return std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / relative;
}

// A fresh directory per test, removed on destruction.
class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = "robustcap_io_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
                       std::to_string(::getpid());
    // Parameterised test names contain '/', which must not create subdirectories.
    for (auto& c : name) {
      if (c == '/') c = '_';
    }
    path_ = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Runs `fn`, expecting robustcap::Error of `kind` whose message contains every one of `parts`.
inline void expect_error(const std::function<void()>& fn, ErrorKind kind, std::initializer_list<std::string> parts) {
  try {
    fn();
    ADD_FAILURE() << "expected robustcap::Error (" << to_string(kind) << "), nothing thrown";
  } catch (const Error& e) {
    EXPECT_EQ(to_string(e.kind()), to_string(kind)) << e.what();
    for (const auto& part : parts) EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
        << "message '" << e.what() << "' lacks '" << part << "'";
  }
}

// The interpreter that has numpy and torch (the first python3 on PATH may not): $ROBUSTCAP_PYTHON
// or the system one.
inline std::string python_interpreter() {
  if (const char* env = std::getenv("ROBUSTCAP_PYTHON")) return env;
  return "/usr/bin/python3";
}

// True when the interpreter exists and can import `module`.
inline bool python_has(const std::string& module) {
  const std::string python = python_interpreter();
  if (!std::filesystem::exists(python)) return false;
  const std::string cmd = python + " -c 'import " + module + "' >/dev/null 2>&1";
  return std::system(cmd.c_str()) == 0;
}

// Writes `script` to the scratch dir and runs it with `args`; returns the exit status, output in `log`.
inline int run_python(const ScratchDir& dir, const std::string& script, const std::string& args, std::string& log) {
  const auto script_path = dir / "check.py";
  const auto log_path = dir / "check.log";
  std::ofstream(script_path) << script;
  const std::string cmd = python_interpreter() + " " + script_path.string() + " " + args + " >" +
                          log_path.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  std::ifstream in(log_path);
  log.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return status;
}

}  // namespace robustcap::io::testing
