// HOST:PORT parsing (base/endpoint.h) and the little-endian helpers (base/little_endian.h).
#include "robustcap/base/endpoint.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/base/little_endian.h"

namespace robustcap {
namespace {

std::string message_of(std::string_view text, int min_port = 1) {
  try {
    (void)parse_endpoint(text, "--to", min_port);
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kValue);
    return e.what();
  }
  return "accepted";
}

TEST(Endpoint, SplitsAtTheLastColonAndChecksThePort) {
  const Endpoint e = parse_endpoint("127.0.0.1:39539", "--vmc");
  EXPECT_EQ(e.host, "127.0.0.1");
  EXPECT_EQ(e.port, 39539);
  EXPECT_EQ(parse_endpoint("my-pc.local:6969", "--vmc").host, "my-pc.local");
  EXPECT_EQ(parse_endpoint("::1:80", "--vmc").host, "::1");
  EXPECT_EQ(parse_endpoint("0.0.0.0:0", "--listen", 0).port, 0);
  EXPECT_EQ(message_of("nohost"), "--to: expected HOST:PORT, got 'nohost'");
  EXPECT_EQ(message_of(":80"), "--to: expected HOST:PORT, got ':80'");
  EXPECT_EQ(message_of("h:"), "--to: expected a port 1..65535 after ':', got ''");
  EXPECT_EQ(message_of("h:0"), "--to: expected a port 1..65535 after ':', got '0'");
  EXPECT_EQ(message_of("h:65536"), "--to: expected a port 1..65535 after ':', got '65536'");
  EXPECT_EQ(message_of("h:80x"), "--to: expected a port 1..65535 after ':', got '80x'");
  EXPECT_EQ(message_of("h:-1", 0), "--to: expected a port 0..65535 after ':', got '-1'");
}

TEST(LittleEndian, StoresLowByteFirstAndRoundTrips) {
  std::array<std::uint8_t, 8> b{};
  store_le<std::uint32_t>(b.data(), 0x01020304u);
  EXPECT_EQ(b[0], 0x04);
  EXPECT_EQ(b[3], 0x01);
  EXPECT_EQ(load_le<std::uint32_t>(b.data()), 0x01020304u);
  store_le<std::int64_t>(b.data(), -2);
  EXPECT_EQ(b[0], 0xfe);
  EXPECT_EQ(b[7], 0xff);
  EXPECT_EQ(load_le<std::int64_t>(b.data()), -2);
  store_le<float>(b.data(), 1.0f);  // 0x3f800000
  EXPECT_EQ(b[3], 0x3f);
  EXPECT_EQ(b[2], 0x80);
  EXPECT_EQ(load_le<float>(b.data()), 1.0f);
}

}  // namespace
}  // namespace robustcap
