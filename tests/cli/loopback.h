#pragma once
// Loopback clients for the CLI tests of `robustcap serve`: one HTTP request, a WebSocket client
// (RFC 6455, receive side only) for its HTTP port, and a UDP sink on a free port for what it sends
// (VMC). Every wait is bounded.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

namespace robustcap::testing {

struct HttpResponse {
  int status = 0;      // 0: no response
  std::string body;
};
// One HTTP/1.1 request to 127.0.0.1:port (Connection: close), the whole response read (5 s at most).
inline HttpResponse http_request(int port, const std::string& method, const std::string& path,
                                 const std::string& body = "") {
  HttpResponse r;
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return r;
  }
  const std::string req = method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Length: " +
                          std::to_string(body.size()) + "\r\n\r\n" + body;
  ::send(fd, req.data(), req.size(), 0);
  std::string text;
  char buf[4096];
  for (;;) {
    pollfd pf{fd, POLLIN, 0};
    if (::poll(&pf, 1, 5000) <= 0) break;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    text.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  if (text.rfind("HTTP/1.1 ", 0) == 0) r.status = std::atoi(text.c_str() + 9);
  const auto head_end = text.find("\r\n\r\n");
  if (head_end != std::string::npos) r.body = text.substr(head_end + 4);
  return r;
}

class WsClient {
 public:
  bool connect(int port, const std::string& path) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return false;
    const std::string req = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                            "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
    if (::send(fd_, req.data(), req.size(), 0) != static_cast<ssize_t>(req.size())) return false;
    std::string head;
    char c;
    while (head.find("\r\n\r\n") == std::string::npos) {
      if (!read_exact(reinterpret_cast<std::uint8_t*>(&c), 1, 5000)) return false;
      head += c;
    }
    return head.rfind("HTTP/1.1 101", 0) == 0;
  }
  // The next text message, or false after `timeout_ms` without one.
  bool next_text(std::string& out, int timeout_ms) {
    std::uint8_t h[2];
    if (!read_exact(h, 2, timeout_ms)) return false;
    std::uint64_t n = h[1] & 0x7f;
    if (n == 126) {
      std::uint8_t b[2];
      if (!read_exact(b, 2, 1000)) return false;
      n = (b[0] << 8) | b[1];
    } else if (n == 127) {
      std::uint8_t b[8];
      if (!read_exact(b, 8, 1000)) return false;
      n = 0;
      for (int k = 0; k < 8; ++k) n = (n << 8) | b[k];
    }
    out.resize(n);
    if (n && !read_exact(reinterpret_cast<std::uint8_t*>(out.data()), n, 1000)) return false;
    return (h[0] & 0x0f) == 1 ? true : next_text(out, timeout_ms);
  }
  ~WsClient() {
    if (fd_ >= 0) ::close(fd_);
  }

 private:
  bool read_exact(std::uint8_t* p, std::size_t n, int timeout_ms) {
    while (n) {
      pollfd pf{fd_, POLLIN, 0};
      if (::poll(&pf, 1, timeout_ms) <= 0) return false;
      const ssize_t r = ::recv(fd_, p, n, 0);
      if (r <= 0) return false;
      p += r;
      n -= static_cast<std::size_t>(r);
    }
    return true;
  }
  int fd_ = -1;
};

// A UDP socket on a free loopback port that keeps every datagram (bounded waits).
class UdpSink {
 public:
  UdpSink() {
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    const int big = 8 << 20;
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  }
  ~UdpSink() { ::close(fd_); }
  int port() const { return port_; }
  // Datagrams until `count` arrived or `quiet_ms` pass without one.
  std::vector<std::string> receive(std::size_t count, int quiet_ms) {
    std::vector<std::string> out;
    std::vector<char> buf(65536);
    while (out.size() < count) {
      pollfd pf{fd_, POLLIN, 0};
      if (::poll(&pf, 1, quiet_ms) <= 0) break;
      const ssize_t n = ::recv(fd_, buf.data(), buf.size(), 0);
      if (n > 0) out.emplace_back(buf.data(), static_cast<std::size_t>(n));
    }
    return out;
  }

 private:
  int fd_ = -1;
  int port_ = 0;
};

}  // namespace robustcap::testing
