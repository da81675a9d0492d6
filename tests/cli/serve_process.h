#pragma once
// `robustcap serve` as a child process for the live end-to-end tests: started with the test's
// arguments, its stdout and stderr in files of the test's directory, the bound ports read from the
// first line it prints, stopped with SIGTERM (its exit code checked), or killed when the test ends
// with it still running. Declare it after the TestDir it writes into, so it is gone first.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "cli_runner.h"

namespace robustcap::testing {

class ServeProcess {
 public:
  ServeProcess() = default;
  ServeProcess(const ServeProcess&) = delete;
  ServeProcess& operator=(const ServeProcess&) = delete;
  // Kills a server still running (a test that failed before stop()).
  ~ServeProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }

  // Starts `robustcap serve ARGS` with stdout in DIR/serve.out and stderr in DIR/serve.err; returns
  // its first stdout line (the bound addresses, "serve: udp ..."), or "" when none came in 20 s.
  std::string start(const std::filesystem::path& dir, const std::vector<std::string>& args) {
    const std::filesystem::path out = dir / "serve.out";
    err_ = dir / "serve.err";
    pid_ = ::fork();
    if (pid_ == 0) {
      std::freopen(out.c_str(), "w", stdout);
      std::freopen(err_.c_str(), "w", stderr);
      std::vector<char*> argv{const_cast<char*>(ROBUSTCAP_CLI), const_cast<char*>("serve")};
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      ::execv(ROBUSTCAP_CLI, argv.data());
      ::_exit(127);
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string s = slurp(out);
      if (s.find('\n') != std::string::npos) return s;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return {};
  }

  // What the server wrote to stderr so far (for failure messages).
  std::string errors() const { return slurp(err_); }

  // Asks the server to stop (SIGTERM) and returns its exit code (-1 when it did not exit normally
// or was not running).
  int stop() {
    if (pid_ <= 0) return -1;
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  // Kills the server at once (SIGKILL: no cleanup, as a crash or `kill -9`).
  void kill_now() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
  std::filesystem::path err_;
};

// The port printed right after `key` in the server's first line ("udp 127.0.0.1:", "http://127.0.0.1:"),
// or -1 when `key` is not there.
inline int port_after(const std::string& text, const std::string& key) {
  const auto p = text.find(key);
  return p == std::string::npos ? -1 : std::atoi(text.c_str() + p + key.size());
}

}  // namespace robustcap::testing
