#pragma once
// A SlimeVR tracker simulator written from the tracker firmware's behaviour
// (SlimeVR/SlimeVR-Tracker-ESP: src/network/connection.cpp, packets.h), not from robustcap's server:
// its own big-endian encoder and its own reading of the server's datagrams, so that a test of the
// server against it is a test against the firmware's protocol.
//
// What the firmware does, and so this simulator:
//   - Not connected: every handshake_interval (the firmware: 1 s) it sends its handshake (type 3,
//     packet number 0: board, IMU type, MCU, three unused ints, protocol version, firmware version
//     as u8 length + chars, MAC, tracker type, then vendor strings) to the server address (the
//     firmware: broadcast, port 6969), and reads every datagram that arrives: one with 3 in its
//     first byte and "Hey OVR =D 5" after it is the reply; its sender becomes the server.
//   - Connected: each sensor's info (type 15) once at once and then every second until the server
//     acknowledges it (a datagram of type 15, >= 6 bytes, sensor id at byte 4); a feature-flags
//     request (22) every 500 ms, at most 15 times, until the server answers; the server's heartbeat
//     (type 1, read from byte 3) is answered with a heartbeat (0); a ping (10) is sent back whole;
//     rotation data (17: sensor, data type 1, f32 x, y, z, w, accuracy) then acceleration (4: f32 x,
//     y, z, sensor) per sensor at the stream rate. Every packet but the handshake carries the next
//     packet number (it never restarts). Battery (12) and signal strength (19, sensor 255) now and then.
//   - No datagram from the server for 3 s: back to not connected (the handshake again).
// Test options: packet loss and reordering (a datagram held back and sent after the next one).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "robustcap/math/rotation.h"

namespace robustcap::live::testing {

// One sensor's reading at time t_s: unit quaternion (w, x, y, z), sensor -> the tracker's inertial
// frame, and linear acceleration in the sensor frame (m/s^2).
using TrackerMotion = std::function<void(int tracker, int sensor, double t_s, math::Vec4f& q, math::Vec3f& acc_sensor)>;

struct TrackerSimOptions {
  int sensors = 1;                       // sensors on the tracker (an extension board makes 2)
  double rate_hz = 60.0;                 // rotation + acceleration packets per sensor per second
  double handshake_interval_s = 1.0;     // the firmware's searching period
  double server_timeout_s = 3.0;         // the firmware's TIMEOUT
  double loss = 0.0;                     // probability a datagram is lost
  double reorder = 0.0;                  // probability a datagram is held back behind the next one
  std::int32_t protocol_version = 19;
  std::uint64_t seed = 1;
};

class TrackerSim {
 public:
  TrackerSim(int index, std::uint16_t server_port, TrackerSimOptions options, TrackerMotion motion)
      : index_(index), options_(options), motion_(std::move(motion)), rng_(options.seed * 7919 + static_cast<unsigned>(index)) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    server_.sin_family = AF_INET;
    server_.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    server_.sin_port = htons(server_port);
    mac_ = {0x02, 0x5e, 0x00, 0x00, 0x00, static_cast<std::uint8_t>(index + 1)};
    acked_.assign(static_cast<std::size_t>(options_.sensors), false);
    sent_rotations_.assign(static_cast<std::size_t>(options_.sensors), 0);
  }
  ~TrackerSim() { ::close(fd_); }
  TrackerSim(const TrackerSim&) = delete;
  TrackerSim& operator=(const TrackerSim&) = delete;

  // The sensor id robustcap gives this tracker's sensor `k` (its MAC and the sensor number).
  std::string sensor_id(int k) const {
    char s[32];
    std::snprintf(s, sizeof s, "%02X:%02X:%02X:%02X:%02X:%02X/%d", mac_[0], mac_[1], mac_[2], mac_[3], mac_[4], mac_[5], k);
    return s;
  }

  // Advances to t_s (seconds since the simulation started): reads what arrived, then sends what the
  // firmware would send by now.
  void tick(double t_s) {
    if (powered_off_) return;
    receive(t_s);
    if (!connected_) {
      if (t_s >= next_handshake_s_) {
        next_handshake_s_ = t_s + options_.handshake_interval_s;
        send_handshake();
        ++handshakes_sent_;
      }
      return;
    }
    if (t_s - last_heard_s_ > options_.server_timeout_s) {  // the firmware's timeout
      connected_ = false;
      ++disconnects_;
      std::fill(acked_.begin(), acked_.end(), false);
      next_handshake_s_ = t_s;
      return;
    }
    if (t_s >= next_sensor_info_s_) {
      next_sensor_info_s_ = t_s + 1.0;
      for (int k = 0; k < options_.sensors; ++k)
        if (!acked_[k]) send_sensor_info(k);
    }
    if (!has_server_features_ && feature_requests_ < 15 && t_s >= next_feature_request_s_) {
      next_feature_request_s_ = t_s + 0.5;
      ++feature_requests_;
      Packet p = begin(22);
      p.u8(0x03);  // the tracker's own feature bits (what it sends is not read by the server's reply)
      send(p);
    }
    if (t_s >= next_battery_s_) {
      next_battery_s_ = t_s + 1.0;
      Packet b = begin(12);
      b.f32(3.9f);
      b.f32(0.8f);
      send(b);
      Packet s = begin(19);
      s.u8(255);
      s.u8(static_cast<std::uint8_t>(static_cast<std::int8_t>(-52)));
      send(s);
    }
    const double period = 1.0 / options_.rate_hz;
    if (next_stream_s_ < 0) next_stream_s_ = t_s;
    while (t_s >= next_stream_s_) {
      for (int k = 0; k < options_.sensors; ++k) send_reading(k, next_stream_s_);
      next_stream_s_ += period;
    }
  }

  // Switched off: sends and answers nothing from now on.
  void power_off() { powered_off_ = true; }
  bool connected() const { return connected_; }
  int handshakes_sent() const { return handshakes_sent_; }
  int disconnects() const { return disconnects_; }
  bool acknowledged(int k) const { return acked_[k]; }
  bool has_server_features() const { return has_server_features_; }
  int pings_answered() const { return pings_answered_; }
  int heartbeats_answered() const { return heartbeats_answered_; }
  std::uint64_t rotations_sent(int k) const { return sent_rotations_[k]; }  // that left the socket (not lost)
  std::uint64_t reordered() const { return reordered_; }
  // A raw datagram from this tracker's socket (for malformed-input tests).
  void send_raw(const std::vector<std::uint8_t>& bytes) {
    ::sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&server_), sizeof server_);
  }

 private:
  struct Packet {
    std::vector<std::uint8_t> b;
    bool is_rotation = false;
    int sensor = -1;
    template <typename T> void be(T v) {
      std::uint8_t x[sizeof(T)];
      std::memcpy(x, &v, sizeof(T));
      if constexpr (std::endian::native == std::endian::little) std::reverse(x, x + sizeof(T));
      b.insert(b.end(), x, x + sizeof(T));
    }
    void u8(std::uint8_t v) { b.push_back(v); }
    void u16(std::uint16_t v) { be(v); }
    void u32(std::uint32_t v) { be(v); }
    void i32(std::int32_t v) { be(v); }
    void u64(std::uint64_t v) { be(v); }
    void f32(float v) { be(v); }
    void short_string(const std::string& s) {
      u8(static_cast<std::uint8_t>(s.size()));
      b.insert(b.end(), s.begin(), s.end());
    }
  };
  // The firmware's sendPacketType: three zero bytes and the type; then the next packet number.
  Packet begin(std::uint8_t type) {
    Packet p;
    p.u32(type);
    p.u64(packet_number_++);
    return p;
  }
  void send_handshake() {
    Packet p;
    p.u32(3);
    p.u64(0);
    p.i32(4);    // board
    p.i32(10);   // IMU type of sensor 0
    p.i32(2);    // MCU
    p.i32(0);
    p.i32(0);
    p.i32(0);
    p.i32(options_.protocol_version);
    p.short_string("0.5.3");
    p.b.insert(p.b.end(), mac_.begin(), mac_.end());
    p.u8(0);  // tracker type
    p.short_string("Simulated");
    p.short_string("https://example.invalid");
    p.short_string("sim tracker");
    p.short_string("");
    p.short_string("");
    // The handshake goes out whatever the loss setting: the retry is what the tests exercise.
    ::sendto(fd_, p.b.data(), p.b.size(), 0, reinterpret_cast<const sockaddr*>(&server_), sizeof server_);
  }
  void send_sensor_info(int k) {
    Packet p = begin(15);
    p.u8(static_cast<std::uint8_t>(k));
    p.u8(1);     // SENSOR_OK
    p.u8(10);    // IMU type
    p.u16(0);    // sensor config bits
    p.u8(1);     // rest calibration done
    p.u8(0);     // position
    p.u8(1);     // data type: rotation
    p.f32(static_cast<float>(options_.rate_hz));
    p.f32(static_cast<float>(options_.rate_hz));
    send(p);
  }
  void send_reading(int k, double t_s) {
    math::Vec4f q;
    math::Vec3f acc;
    motion_(index_, k, t_s, q, acc);
    Packet r = begin(17);
    r.u8(static_cast<std::uint8_t>(k));
    r.u8(1);  // DATA_TYPE_NORMAL
    r.f32(q[1]);
    r.f32(q[2]);
    r.f32(q[3]);
    r.f32(q[0]);
    r.u8(3);  // accuracy
    r.is_rotation = true;
    r.sensor = k;
    send(r);
    Packet a = begin(4);
    a.f32(acc.x());
    a.f32(acc.y());
    a.f32(acc.z());
    a.u8(static_cast<std::uint8_t>(k));
    send(a);
  }
  void send(Packet& p) {
    if (held_) {  // the held-back datagram goes out after this one
      Packet later = std::move(*held_);
      held_.reset();
      transmit(p);
      transmit(later);
      return;
    }
    if (std::bernoulli_distribution(options_.reorder)(rng_)) {
      held_ = std::move(p);
      ++reordered_;
      return;
    }
    transmit(p);
  }
  void transmit(const Packet& p) {
    if (std::bernoulli_distribution(options_.loss)(rng_)) return;
    if (::sendto(fd_, p.b.data(), p.b.size(), 0, reinterpret_cast<const sockaddr*>(&server_), sizeof server_) ==
            static_cast<ssize_t>(p.b.size()) &&
        p.is_rotation)
      ++sent_rotations_[p.sensor];
  }
  void receive(double t_s) {
    std::array<std::uint8_t, 1500> m;
    for (;;) {
      sockaddr_in from{};
      socklen_t n_from = sizeof from;
      const ssize_t n = ::recvfrom(fd_, m.data(), m.size(), MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &n_from);
      if (n <= 0) return;
      if (!connected_) {  // searchForServer: only the handshake reply counts
        if (m[0] == 3 && n >= 13 && std::memcmp(m.data() + 1, "Hey OVR =D 5", 12) == 0) {
          connected_ = true;
          server_ = from;
          last_heard_s_ = t_s;
          has_server_features_ = false;
          feature_requests_ = 0;
          next_sensor_info_s_ = t_s;
          next_stream_s_ = -1;
        }
        continue;
      }
      last_heard_s_ = t_s;
      if (n < 4) continue;
      switch (m[3]) {
        case 1: {  // heartbeat
          Packet h = begin(0);
          send(h);
          ++heartbeats_answered_;
          break;
        }
        case 10:  // ping: the whole datagram back
          if (!std::bernoulli_distribution(options_.loss)(rng_))
            ::sendto(fd_, m.data(), static_cast<std::size_t>(n), 0, reinterpret_cast<const sockaddr*>(&server_), sizeof server_);
          ++pings_answered_;
          break;
        case 15:  // sensor info acknowledgement
          if (n >= 6 && m[4] < acked_.size()) acked_[m[4]] = true;
          break;
        case 22:
          if (n >= 13) has_server_features_ = true;
          break;
        default:
          break;
      }
    }
  }

  int index_;
  TrackerSimOptions options_;
  TrackerMotion motion_;
  std::mt19937_64 rng_;
  int fd_ = -1;
  sockaddr_in server_{};
  std::array<std::uint8_t, 6> mac_{};
  bool connected_ = false, powered_off_ = false;
  double next_handshake_s_ = 0, last_heard_s_ = 0, next_sensor_info_s_ = 0, next_feature_request_s_ = 0, next_battery_s_ = 0;
  double next_stream_s_ = -1;
  bool has_server_features_ = false;
  int feature_requests_ = 0;
  std::uint64_t packet_number_ = 1;
  std::vector<bool> acked_;
  std::vector<std::uint64_t> sent_rotations_;
  std::optional<Packet> held_;
  std::uint64_t reordered_ = 0;
  int handshakes_sent_ = 0, disconnects_ = 0, pings_answered_ = 0, heartbeats_answered_ = 0;
};

// Several trackers run by one thread, ticked every millisecond on a steady clock.
class TrackerFleet {
 public:
  TrackerFleet(int trackers, std::uint16_t server_port, TrackerSimOptions options, TrackerMotion motion) {
    for (int k = 0; k < trackers; ++k) {
      TrackerSimOptions o = options;
      o.seed = options.seed + static_cast<std::uint64_t>(k);
      sims_.push_back(std::make_unique<TrackerSim>(k, server_port, o, motion));
    }
  }
  ~TrackerFleet() { stop(); }
  void start() {
    running_ = true;
    thread_ = std::thread([this] {
      const auto t0 = std::chrono::steady_clock::now();
      auto next = t0;
      while (running_) {
        next += std::chrono::milliseconds(1);
        std::this_thread::sleep_until(next);
        const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::lock_guard lock(mutex_);
        for (auto& s : sims_) s->tick(t);
      }
    });
  }
  void stop() {
    running_ = false;
    if (thread_.joinable()) thread_.join();
  }
  // Runs `f` on the trackers between ticks.
  template <typename F> auto with(F f) {
    std::lock_guard lock(mutex_);
    return f(sims_);
  }

 private:
  std::vector<std::unique_ptr<TrackerSim>> sims_;
  std::mutex mutex_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace robustcap::live::testing
