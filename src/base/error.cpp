#include "robustcap/base/error.h"

namespace robustcap {

std::string_view to_string(ErrorKind kind) noexcept {
  switch (kind) {
    case ErrorKind::kIo: return "io";
    case ErrorKind::kFormat: return "format";
    case ErrorKind::kShape: return "shape";
    case ErrorKind::kDtype: return "dtype";
    case ErrorKind::kValue: return "value";
    case ErrorKind::kMissing: return "missing";
    case ErrorKind::kUnsupported: return "unsupported";
    case ErrorKind::kUsage: return "usage";
  }
  return "unknown";
}

}  // namespace robustcap
