#pragma once
// Typed errors for everything that reads files, network packets or user input.
//
// Loaders and parsers throw robustcap::Error with a message that names the input (file, entry,
// packet, line) and says what was expected and what came:
//     "model.npz: J_regressor is [24,100], expected [24,6890]"
// The CLI turns an Error into one line on stderr and exit code 2. The per-frame paths (estimator
// step, server packet handling) never throw: they return a Status instead (see status.h).
#include <stdexcept>
#include <string>
#include <string_view>

namespace robustcap {

enum class ErrorKind {
  kIo,           // the file or socket could not be opened, read or written
  kFormat,       // the bytes are not the format they claim to be (truncated, corrupted, bad syntax)
  kShape,        // an array has the wrong rank or dimensions
  kDtype,        // an array has an unsupported or unexpected element type
  kValue,        // a value is out of range or not finite
  kMissing,      // a required entry, key, tensor or joint is absent
  kUnsupported,  // a valid input that robustcap does not handle
  kUsage,        // wrong combination of options or arguments
};

std::string_view to_string(ErrorKind kind) noexcept;

class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const noexcept { return kind_; }

 private:
  ErrorKind kind_;
};

// "[24,100]" style shape text for messages.
template <typename Container>
std::string shape_string(const Container& dims) {
  std::string s = "[";
  bool first = true;
  for (auto d : dims) {
    if (!first) s += ",";
    s += std::to_string(d);
    first = false;
  }
  return s + "]";
}

}  // namespace robustcap
