#pragma once
// A non-throwing result for the per-frame paths (estimator step, packet handling), where an
// exception would be wrong: a bad frame is an expected event in a live stream, not a bug.
//
// Status never allocates: the message lives in a fixed buffer (truncated if longer), so returning
// an error from a real-time loop is as cheap as returning success.
#include <array>
#include <cstdarg>
#include <cstdio>
#include <string>
#include <string_view>

#include "robustcap/base/error.h"

namespace robustcap {

class [[nodiscard]] Status {
 public:
  // Success.
  Status() noexcept = default;

  // A failure of `kind` with a printf-formatted message ("kp2d[17][2]: expected a confidence in
  // [0,1], got 1.5").
  [[gnu::format(printf, 2, 3)]] static Status failure(ErrorKind kind, const char* format, ...) noexcept {
    Status s;
    s.ok_ = false;
    s.kind_ = kind;
    va_list args;
    va_start(args, format);
    std::vsnprintf(s.message_.data(), s.message_.size(), format, args);
    va_end(args);
    return s;
  }

  bool ok() const noexcept { return ok_; }
  explicit operator bool() const noexcept { return ok_; }
  // Meaningful only when !ok().
  ErrorKind kind() const noexcept { return kind_; }
  std::string_view message() const noexcept { return ok_ ? std::string_view{} : std::string_view(message_.data()); }

  // Throws robustcap::Error when not ok (for callers off the per-frame path, e.g. the CLI).
  void throw_if_error() const {
    if (!ok_) throw Error(kind_, std::string(message()));
  }

 private:
  bool ok_ = true;
  ErrorKind kind_ = ErrorKind::kValue;
  std::array<char, 200> message_{};
};

}  // namespace robustcap
