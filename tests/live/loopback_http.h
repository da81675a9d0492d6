#pragma once
// One HTTP request to a live server's HTTP port over loopback, for the server tests: the reply's
// status code and its body as JSON (discarded when it is not JSON; code 0 when nothing answered).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

namespace robustcap::live::testing {

struct HttpReply {
  int code = 0;
  nlohmann::json body;
};

// The server closes the connection after replying (Connection: close); a 5 s receive timeout.
inline HttpReply http(int port, const std::string& method, const std::string& path, const std::string& body = "") {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval timeout{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  HttpReply reply;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return reply;
  }
  const std::string request = method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Length: " +
                              std::to_string(body.size()) + "\r\n\r\n" + body;
  (void)::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  std::string response;
  char buffer[4096];
  for (ssize_t n; (n = ::recv(fd, buffer, sizeof buffer, 0)) > 0;) response.append(buffer, static_cast<std::size_t>(n));
  ::close(fd);
  if (response.rfind("HTTP/1.1 ", 0) == 0) reply.code = std::stoi(response.substr(9, 3));
  const auto start = response.find("\r\n\r\n");
  if (start != std::string::npos) reply.body = nlohmann::json::parse(response.substr(start + 4), nullptr, false);
  return reply;
}

}  // namespace robustcap::live::testing
