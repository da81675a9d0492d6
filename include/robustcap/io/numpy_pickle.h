#pragma once
// Reader for plain Python pickles of NumPy arrays (what `pickle.dump({"means": a, ...}, f)` writes,
// e.g. SMPLify's gmm_08.pkl): a dict whose values are ndarrays, NumPy scalars, numbers or strings.
// Pickles written by Python 2 (protocol 0-2, raw byte strings) and by Python 3 (protocols 2-5,
// `_codecs.encode` or BINBYTES payloads) both load; arrays in Fortran order come back in C order,
// big-endian arrays little-endian. No code from the file runs: only the NumPy and builtin globals
// that rebuild arrays are accepted, anything else is refused with its name.
#include <cstdint>
#include <filesystem>
#include <span>
#include <string_view>

#include "robustcap/io/npy.h"

namespace robustcap::io {

// The top-level dict as an archive: every value that is an array, a number or a string becomes an
// entry under its key (numbers as 0-d float64/int64, strings as 0-d unicode); other values are
// left out. Throws robustcap::Error naming the file (and opcode offset for pickle errors).
NpzFile read_numpy_pickle(const std::filesystem::path& path);
NpzFile parse_numpy_pickle(std::span<const std::uint8_t> bytes, std::string_view name);

}  // namespace robustcap::io
