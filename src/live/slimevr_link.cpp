#include "robustcap/live/slimevr_link.h"

#include <cmath>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"

namespace robustcap::live {
namespace {

void format_peer(const UdpPeer& p, char* out, std::size_t n) noexcept {
  std::snprintf(out, n, "%u.%u.%u.%u:%u", (p.ip >> 24) & 255u, (p.ip >> 16) & 255u, (p.ip >> 8) & 255u, p.ip & 255u,
                static_cast<unsigned>(p.port));
}

}  // namespace

void SlimeVrOptions::validate() const {
  if (max_trackers < 1 || max_trackers > 256)
    throw Error(ErrorKind::kValue, "SlimeVrOptions.max_trackers: expected 1..256, got " + std::to_string(max_trackers));
  if (!(keepalive_s > 0) || !std::isfinite(keepalive_s))
    throw Error(ErrorKind::kValue, "SlimeVrOptions.keepalive_s: expected a positive number");
  if (!(timeout_s > 0) || !std::isfinite(timeout_s)) throw Error(ErrorKind::kValue, "SlimeVrOptions.timeout_s: expected a positive number");
}

SlimeVrLink::SlimeVrLink(SensorHub& hub, SlimeVrOptions options, SendFunction send, void* send_context)
    : hub_(&hub), options_(options), send_(send), send_context_(send_context) {
  options_.validate();
  trackers_.resize(static_cast<std::size_t>(options_.max_trackers));
}

int SlimeVrLink::tracker_count() const noexcept {
  int n = 0;
  for (const Tracker& t : trackers_) n += t.used;
  return n;
}

SlimeVrLink::Tracker* SlimeVrLink::find(const UdpPeer& peer) noexcept {
  for (Tracker& t : trackers_)
    if (t.used && t.peer == peer) return &t;
  return nullptr;
}

void SlimeVrLink::send(const UdpPeer& to, std::span<const std::uint8_t> bytes) noexcept {
  if (bytes.empty()) return;
  ++counters_.sent;
  if (!send_(send_context_, to, bytes)) ++counters_.send_errors;
}

int SlimeVrLink::add_sensor(Tracker& t, std::uint8_t sensor) noexcept {
  if (sensor >= kMaxSensorsPerTracker) {
    ++counters_.table_full;
    return -1;
  }
  if (t.hub_sensor[sensor] >= 0) return t.hub_sensor[sensor];
  char id[kSensorIdChars];
  if (t.has_mac)
    std::snprintf(id, sizeof id, "%02X:%02X:%02X:%02X:%02X:%02X/%u", t.mac[0], t.mac[1], t.mac[2], t.mac[3], t.mac[4], t.mac[5],
                  static_cast<unsigned>(sensor));
  else {
    char peer[32];
    format_peer(t.peer, peer, sizeof peer);
    std::snprintf(id, sizeof id, "%s/%u", peer, static_cast<unsigned>(sensor));
  }
  const int k = hub_->sensor(SensorSource::kSlimeVr, id);
  if (k < 0) ++counters_.table_full;
  t.hub_sensor[sensor] = k;
  return k;
}

void SlimeVrLink::handshake(const UdpPeer& from, const slimevr::Handshake& h, std::int64_t t_ns) noexcept {
  ++counters_.handshakes;
  Tracker* t = nullptr;
  if (h.has_mac)
    for (Tracker& c : trackers_)
      if (c.used && c.has_mac && c.mac == h.mac) t = &c;  // the same tracker, maybe from a new address
  if (!t) t = find(from);
  if (t && h.has_mac && t->has_mac && t->mac != h.mac) t = nullptr;  // another tracker took over an address
  if (!t) {
    for (Tracker& c : trackers_)
      if (!c.used) {
        t = &c;
        break;
      }
    if (!t) {
      ++counters_.table_full;
      return;
    }
    *t = Tracker{};
    t->used = true;
    t->hub_sensor.fill(-1);
    t->has_mac = h.has_mac;
    t->mac = h.mac;
  }
  // Another tracker that held this address loses it (a DHCP lease moved on).
  for (Tracker& c : trackers_)
    if (&c != t && c.used && c.peer == from) c.peer = UdpPeer{};
  t->peer = from;
  t->firmware = h.firmware;
  t->protocol_version = h.protocol_version;
  t->last_packet_number = 0;
  t->last_heard_ns = t_ns;
  if (h.protocol_version < slimevr::kFirstProtocolWithSensorInfo) (void)add_sensor(*t, 0);
  send(from, std::span(reply_.data(), slimevr::encode_handshake_reply(reply_)));
}

void SlimeVrLink::handle(Tracker& t, const slimevr::Message& m, std::int64_t t_ns) noexcept {
  using slimevr::MessageKind;
  switch (m.kind) {
    case MessageKind::kHeartbeat:
    case MessageKind::kIgnored:
    case MessageKind::kHandshake:  // a repeat inside a bundle: nothing to do
      return;
    case MessageKind::kRotation: {
      const int k = m.sensor < kMaxSensorsPerTracker ? t.hub_sensor[m.sensor] : -1;
      if (k < 0) {
        ++counters_.unknown_sensor;
        return;
      }
      // Packet 23 carries its acceleration; otherwise packet 4 follows (until then: none).
      hub_->add_reading(k, t_ns, m.inertial_q_sensor, m.with_acceleration ? m.acc_sensor : Vec3f::Zero());
      ++counters_.readings;
      return;
    }
    case MessageKind::kAcceleration: {
      const int k = m.sensor < kMaxSensorsPerTracker ? t.hub_sensor[m.sensor] : -1;
      if (k < 0) {
        ++counters_.unknown_sensor;
        return;
      }
      hub_->set_latest_acceleration(k, m.acc_sensor);
      return;
    }
    case MessageKind::kSensorInfo:
      (void)add_sensor(t, m.sensor);
      send(t.peer, std::span(reply_.data(), slimevr::encode_sensor_info_ack(m.sensor, m.sensor_status, reply_)));
      return;
    case MessageKind::kFeatureFlags:
      send(t.peer, std::span(reply_.data(), slimevr::encode_feature_flags(reply_)));
      return;
    case MessageKind::kPong:
      if (m.ping_id == t.ping_id && t.ping_sent_ns > 0) t.ping_ms = static_cast<double>(t_ns - t.ping_sent_ns) * 1e-6;
      return;
    case MessageKind::kBatteryLevel:
      for (int k : t.hub_sensor)
        if (k >= 0) hub_->set_battery(k, m.battery_fraction, m.battery_volts);
      return;
    case MessageKind::kSignalStrength:
      for (int k : t.hub_sensor)
        if (k >= 0) hub_->set_signal(k, m.signal_dbm);
      return;
  }
}

void SlimeVrLink::receive(const UdpPeer& from, std::span<const std::uint8_t> bytes, std::int64_t t_ns) noexcept {
  ++counters_.datagrams;
  const Status st = slimevr::parse_datagram(bytes, datagram_);
  if (!st) {
    ++(st.kind() == ErrorKind::kFormat ? counters_.bad_format : counters_.bad_value);
    return;
  }
  if (datagram_.count == 1 && datagram_.messages[0].kind == slimevr::MessageKind::kHandshake) {
    handshake(from, datagram_.messages[0].handshake, t_ns);
    return;
  }
  Tracker* t = find(from);
  if (!t) {
    ++counters_.unknown_peer;
    return;
  }
  // Number 0 is always taken (the echoed ping carries the server's 0, and so does old firmware's
  // every packet), without moving the tracker's last number, so the order check keeps working.
  const std::uint64_t n = datagram_.packet_number;
  if (n != 0 && n <= t->last_packet_number) {
    ++counters_.out_of_order;
    return;
  }
  if (n != 0) t->last_packet_number = n;
  t->last_heard_ns = t_ns;
  for (int k : t->hub_sensor)  // any datagram: the tracker is alive (a still one sends few rotations)
    if (k >= 0) hub_->note_alive(k, t_ns);
  for (int k = 0; k < datagram_.count; ++k) handle(*t, datagram_.messages[k], t_ns);
}

void SlimeVrLink::keep_alive(std::int64_t now_ns) noexcept {
  const auto period_ns = static_cast<std::int64_t>(options_.keepalive_s * 1e9);
  for (Tracker& t : trackers_) {
    if (!t.used || t.peer.port == 0 || now_ns - t.last_keepalive_ns < period_ns) continue;
    t.last_keepalive_ns = now_ns;
    send(t.peer, std::span(reply_.data(), slimevr::encode_heartbeat(reply_)));
    t.ping_id = next_ping_id_++;
    t.ping_sent_ns = now_ns;
    send(t.peer, std::span(reply_.data(), slimevr::encode_ping(t.ping_id, reply_)));
  }
}

nlohmann::json SlimeVrLink::stats_json(std::int64_t now_ns) const {
  nlohmann::json trackers = nlohmann::json::array();
  for (const Tracker& t : trackers_) {
    if (!t.used) continue;
    char peer[32], mac[24] = "";
    format_peer(t.peer, peer, sizeof peer);
    if (t.has_mac)
      std::snprintf(mac, sizeof mac, "%02X:%02X:%02X:%02X:%02X:%02X", t.mac[0], t.mac[1], t.mac[2], t.mac[3], t.mac[4], t.mac[5]);
    int sensors = 0;
    for (int k : t.hub_sensor) sensors += k >= 0;
    trackers.push_back({{"mac", mac},
                        {"address", peer},
                        {"firmware", std::string(t.firmware.data())},
                        {"protocol", t.protocol_version},
                        {"sensors", sensors},
                        {"timed_out", static_cast<double>(now_ns - t.last_heard_ns) * 1e-9 > options_.timeout_s},
                        {"ping_ms", t.ping_ms}});
  }
  const SlimeVrCounters& c = counters_;
  return {{"trackers", trackers},        {"datagrams", c.datagrams},       {"bad_format", c.bad_format},
          {"bad_value", c.bad_value},    {"out_of_order", c.out_of_order}, {"unknown_peer", c.unknown_peer},
          {"unknown_sensor", c.unknown_sensor}, {"table_full", c.table_full}, {"handshakes", c.handshakes},
          {"readings", c.readings},      {"sent", c.sent},                 {"send_errors", c.send_errors}};
}

}  // namespace robustcap::live
