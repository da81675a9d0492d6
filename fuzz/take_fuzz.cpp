// Fuzz target: a take (the live recording format of live/recording.h) as `take list`, `take
// export` and `replay` read it from a folder that may hold anything: live::parse_recording, then
// live::summarize_take over its records (every input parsed as a packet, every output deserialised).
#include <cstdint>

#include "io_fuzz.h"
#include "robustcap/live/take.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("take_fuzz", [&] {
    const robustcap::live::Recording r = robustcap::live::parse_recording({data, size}, "fuzz.rec");
    (void)robustcap::live::summarize_take(r, "fuzz");
  });
  return 0;
}
