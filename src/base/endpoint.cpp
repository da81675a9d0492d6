#include "robustcap/base/endpoint.h"

#include <charconv>

#include "robustcap/base/error.h"

namespace robustcap {

Endpoint parse_endpoint(std::string_view text, std::string_view option, int min_port) {
  const std::string name(option);
  const auto colon = text.rfind(':');
  if (colon == std::string_view::npos || colon == 0)
    throw Error(ErrorKind::kValue, name + ": expected HOST:PORT, got '" + std::string(text) + "'");
  const std::string_view port_text = text.substr(colon + 1);
  int port = -1;
  const auto [end, ec] = std::from_chars(port_text.data(), port_text.data() + port_text.size(), port);
  if (port_text.empty() || ec != std::errc() || end != port_text.data() + port_text.size() || port < min_port ||
      port > 65535)
    throw Error(ErrorKind::kValue, name + ": expected a port " + std::to_string(min_port) + "..65535 after ':', got '" +
                                       std::string(port_text) + "'");
  return {std::string(text.substr(0, colon)), port};
}

}  // namespace robustcap
