#pragma once
// The precision of a recurrent net's step weights (RecurrentNet::with_precision).
//
// kFp32 is the faithful path (the authors' weights as trained). kBf16 rounds every step weight to
// bfloat16 once, at load, and computes in fp32. kInt8 quantises the LSTM weights (98% of a
// paper-width net's bytes) symmetrically per row (and per source matrix of a fused LSTM row) and
// each step's inputs per vector, with exact integer dot products; linear1 and linear2 stay bf16
// (int8 there, on inputs of mixed scales and outputs in metres, cost 7x the joint-angle error).
// Either way the init_net stays fp32. docs/performance.md has the details.
#include <cstdint>
#include <optional>
#include <string_view>

namespace robustcap::nn {

enum class Precision : std::uint8_t { kFp32, kBf16, kInt8 };

// "fp32", "bf16", "int8".
std::string_view to_string(Precision precision) noexcept;
// The inverse of to_string (exact, lower case); nullopt for anything else.
std::optional<Precision> parse_precision(std::string_view text) noexcept;

}  // namespace robustcap::nn
