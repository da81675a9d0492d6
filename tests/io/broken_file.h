#pragma once
// The malformed-file cases of the motion-file readers (BVH, ASF/AMC): reading a file under
// tests/data/motion/broken must fail with an Error of the expected kind whose message names the
// file and line and says what is wrong.
#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::testing {

struct BrokenCase {
  const char* file;
  ErrorKind kind;
  const char* line;    // "file:line" prefix expected in the message
  const char* phrase;  // what the message must say
};

// Runs `read` (which reads `c.file`) and checks it throws the case's Error.
inline void expect_read_fails(const BrokenCase& c, const std::function<void()>& read) {
  try {
    read();
    FAIL() << c.file << " was accepted";
  } catch (const Error& e) {
    const std::string message = e.what();
    EXPECT_EQ(e.kind(), c.kind) << message;
    EXPECT_NE(message.find(c.line), std::string::npos) << message;
    EXPECT_NE(message.find(c.phrase), std::string::npos) << message;
  }
}

}  // namespace robustcap::testing
