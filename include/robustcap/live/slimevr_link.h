#pragma once
// The server side of SlimeVR tracker connections (slimevr.h is the wire format): what the SlimeVR
// server does towards trackers, so that unmodified tracker firmware streams to robustcap.
//
//   - A tracker looks for the server by sending its handshake (packet 3) to the broadcast address,
//     port 6969, once a second until a reply comes; the link answers every handshake with the
//     handshake reply, from the port the tracker will then talk to. A tracker is known by its MAC
//     (a new address for the same MAC is the same tracker, reconnected), else by its address.
//   - Sensor info (15) creates the sensor and is acknowledged (the firmware re-sends it each second
//     until acknowledged). Firmware of protocol < 9 sends none: its sensor 0 exists from the
//     handshake. Feature flags (22) are answered with none set (so the firmware does not bundle).
//   - keep_alive(), called often: every keepalive_s each tracker gets a heartbeat (1) and a ping
//     (10, which it echoes); the firmware drops the connection after 3 s without any datagram from
//     the server and goes back to the handshake. A tracker silent for timeout_s is reported timed
//     out (its sensors' readings stop and the hub reports them held, then missing). Every datagram of
//     a tracker tells the hub its sensors are alive (SensorHub::note_alive): the firmware sends fewer
//     rotations while a tracker lies still (OPTIMIZE_UPDATES), which is held, not missing.
//   - Packet numbers count up per tracker; a datagram whose number is not above the tracker's last
//     is dropped (counted out_of_order), as the SlimeVR server does: readings carry no sensor time,
//     so a late one is older than what already arrived. Number 0 (the echoed ping, old firmware) is
//     always taken and leaves the last number as it was (the SlimeVR server resets it to 0).
//   - Rotation (17 normal, 1, 16, 23) is a reading of that sensor at its arrival time; an
//     acceleration packet (4, sent right after the rotation) replaces that reading's acceleration.
//     Battery (12) and signal (19) belong to the tracker and are shown for each of its sensors.
//   - A datagram that does not parse, or comes from an address that never sent a handshake, is
//     dropped and counted; nothing a tracker sends stops the link.
//
// The link allocates its tables at construction; receive() and keep_alive() never allocate or
// throw. Not thread-safe (the server runs it on its SlimeVR thread, under the hub's mutex).
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "robustcap/live/sensor_hub.h"
#include "robustcap/live/slimevr.h"

namespace robustcap::live {

struct SlimeVrOptions {
  int max_trackers = 16;        // trackers remembered (a handshake beyond is dropped, counted)
  double keepalive_s = 0.5;     // heartbeat and ping period per tracker (the SlimeVR server's)
  double timeout_s = 1.0;       // silent longer: reported timed out (the SlimeVR server's)
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

// An IPv4 address and port in host byte order.
struct UdpPeer {
  std::uint32_t ip = 0;
  std::uint16_t port = 0;
  bool operator==(const UdpPeer&) const = default;
};

struct SlimeVrCounters {
  std::uint64_t datagrams = 0;        // received
  std::uint64_t bad_format = 0;       // did not parse (kFormat)
  std::uint64_t bad_value = 0;        // parsed, a non-finite or impossible value (kValue)
  std::uint64_t out_of_order = 0;     // packet number not above the tracker's last
  std::uint64_t unknown_peer = 0;     // not a handshake, from an address without one
  std::uint64_t unknown_sensor = 0;   // a reading of a sensor the tracker never announced
  std::uint64_t table_full = 0;       // a tracker or sensor beyond max_trackers / the hub's table
  std::uint64_t handshakes = 0;
  std::uint64_t readings = 0;         // rotations handed to the hub
  std::uint64_t sent = 0, send_errors = 0;
};

class SlimeVrLink {
 public:
  // Sends one datagram to a tracker; returns false when it could not be sent. Never throws.
  using SendFunction = bool (*)(void* context, const UdpPeer& to, std::span<const std::uint8_t> bytes) noexcept;

  // `hub` must outlive the link.
  SlimeVrLink(SensorHub& hub, SlimeVrOptions options, SendFunction send, void* send_context);

  // One datagram from `from`, arrived at t_ns (the hub's clock).
  void receive(const UdpPeer& from, std::span<const std::uint8_t> bytes, std::int64_t t_ns) noexcept;
  // Heartbeats and pings that are due at now_ns.
  void keep_alive(std::int64_t now_ns) noexcept;

  const SlimeVrCounters& counters() const noexcept { return counters_; }
  int tracker_count() const noexcept;
  // {"trackers": [{"id", "address", "firmware", "protocol", "sensors", "timed_out", "ping_ms"}],
  //  "datagrams", "bad_format", ...}: for /stats. Allocates.
  nlohmann::json stats_json(std::int64_t now_ns) const;

 private:
  static constexpr int kMaxSensorsPerTracker = 8;
  struct Tracker {
    bool used = false;
    UdpPeer peer;
    bool has_mac = false;
    std::array<std::uint8_t, 6> mac{};
    std::array<char, 64> firmware{};
    std::int32_t protocol_version = 0;
    std::uint64_t last_packet_number = 0;
    std::int64_t last_heard_ns = 0, last_keepalive_ns = 0, ping_sent_ns = 0;
    std::uint32_t ping_id = 0;
    double ping_ms = -1;
    std::array<int, kMaxSensorsPerTracker> hub_sensor{};  // hub index per sensor id, -1 unknown
  };
  Tracker* find(const UdpPeer& peer) noexcept;
  void handshake(const UdpPeer& from, const slimevr::Handshake& h, std::int64_t t_ns) noexcept;
  int add_sensor(Tracker& t, std::uint8_t sensor) noexcept;
  void handle(Tracker& t, const slimevr::Message& m, std::int64_t t_ns) noexcept;
  void send(const UdpPeer& to, std::span<const std::uint8_t> bytes) noexcept;

  SensorHub* hub_;
  SlimeVrOptions options_;
  SendFunction send_;
  void* send_context_;
  std::vector<Tracker> trackers_;
  slimevr::Datagram datagram_;
  std::array<std::uint8_t, 128> reply_{};
  std::uint32_t next_ping_id_ = 0x5eed0001u;
  SlimeVrCounters counters_;
};

}  // namespace robustcap::live
