#include "robustcap/nn/precision.h"

namespace robustcap::nn {

std::string_view to_string(Precision precision) noexcept {
  switch (precision) {
    case Precision::kFp32:
      return "fp32";
    case Precision::kBf16:
      return "bf16";
    case Precision::kInt8:
      return "int8";
  }
  return "unknown";
}

std::optional<Precision> parse_precision(std::string_view text) noexcept {
  for (auto p : {Precision::kFp32, Precision::kBf16, Precision::kInt8}) {
    if (text == to_string(p)) return p;
  }
  return std::nullopt;
}

}  // namespace robustcap::nn
