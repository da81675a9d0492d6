#pragma once
// "HOST:PORT" as the command line takes it (--vmc, --to, --listen): one parser, one message.
#include <string>
#include <string_view>

namespace robustcap {

struct Endpoint {
  std::string host;  // what precedes the last ':' (an IPv4 address or a host name; not resolved here)
  int port = 0;
};

// Splits at the last ':' and reads the port in min_port..65535. Throws robustcap::Error(kValue)
// naming the option: "--vmc: expected HOST:PORT, got 'x'", "--vmc: expected a port 1..65535 after
// ':', got '70000'".
Endpoint parse_endpoint(std::string_view text, std::string_view option, int min_port = 1);

}  // namespace robustcap
