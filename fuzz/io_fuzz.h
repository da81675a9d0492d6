#pragma once
// For the file-format fuzz targets: runs a parser on untrusted bytes, where rejecting the input
// with robustcap::Error (a message naming the file and the problem) is the expected outcome and
// anything else (a crash, another exception type, an error without a message) is a bug.
#include <cstdio>
#include <cstdlib>
#include <exception>

#include "robustcap/base/error.h"

namespace robustcap::fuzz {

template <typename Parse>
void expect_parse_or_error(const char* target, Parse&& parse) {
  try {
    parse();
  } catch (const robustcap::Error& e) {
    if (e.what() == nullptr || e.what()[0] == '\0') {
      std::fprintf(stderr, "%s: an error without a message\n", target);
      std::abort();
    }
  }
}

}  // namespace robustcap::fuzz
