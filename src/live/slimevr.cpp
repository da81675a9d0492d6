#include "robustcap/live/slimevr.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace robustcap::live::slimevr {
namespace {

// A bounds-checked big-endian reader over one packet's payload.
struct Reader {
  const std::uint8_t* p;
  std::size_t n;
  std::size_t at = 0;
  std::size_t remaining() const noexcept { return n - at; }
  template <typename T> bool read(T& v) noexcept {
    if (remaining() < sizeof(T)) return false;
    std::uint8_t b[sizeof(T)];
    for (std::size_t k = 0; k < sizeof(T); ++k) b[k] = p[at + sizeof(T) - 1 - k];  // big -> little
    if constexpr (std::endian::native == std::endian::big)
      for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
    std::memcpy(&v, b, sizeof(T));
    at += sizeof(T);
    return true;
  }
};

struct Writer {
  std::span<std::uint8_t> out;
  std::size_t at = 0;
  template <typename T> void write(T v) noexcept {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if constexpr (std::endian::native == std::endian::little)
      for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
    std::memcpy(out.data() + at, b, sizeof(T));
    at += sizeof(T);
  }
};

Status too_short(std::uint32_t type, std::size_t got) noexcept {
  return Status::failure(ErrorKind::kFormat, "slimevr packet %u: payload of %zu bytes is too short for its type", type, got);
}

Status read_quaternion_f32(Reader& r, std::uint32_t type, Vec4f& q) noexcept {
  float x, y, z, w;
  if (!r.read(x) || !r.read(y) || !r.read(z) || !r.read(w)) return too_short(type, r.n);
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z) || !std::isfinite(w))
    return Status::failure(ErrorKind::kValue, "slimevr packet %u: quaternion: expected finite numbers", type);
  const Vec4f v(w, x, y, z);
  const float norm = v.norm();
  if (!(std::abs(norm - 1.0f) <= 0.1f))
    return Status::failure(ErrorKind::kValue, "slimevr packet %u: quaternion: expected |q| = 1 +- 0.1, got %g", type,
                           static_cast<double>(norm));
  q = v / norm;
  return {};
}

Status read_vector_f32(Reader& r, std::uint32_t type, Vec3f& a) noexcept {
  float x, y, z;
  if (!r.read(x) || !r.read(y) || !r.read(z)) return too_short(type, r.n);
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
    return Status::failure(ErrorKind::kValue, "slimevr packet %u: acceleration: expected finite numbers", type);
  a = Vec3f(x, y, z);
  return {};
}

// One packet's payload (after its type and, outside bundles, its number).
Status parse_payload(std::uint32_t type, Reader r, Message& m) noexcept {
  m = Message{};
  m.type = type;
  switch (static_cast<PacketType>(type)) {
    case PacketType::kHeartbeat:
      m.kind = MessageKind::kHeartbeat;
      return {};
    case PacketType::kRotation:
    case PacketType::kRotation2:
      m.kind = MessageKind::kRotation;
      m.sensor = type == static_cast<std::uint32_t>(PacketType::kRotation) ? 0 : 1;
      return read_quaternion_f32(r, type, m.inertial_q_sensor);
    case PacketType::kRotationData: {
      std::uint8_t data_type = 0;
      if (!r.read(m.sensor) || !r.read(data_type)) return too_short(type, r.n);
      if (Status st = read_quaternion_f32(r, type, m.inertial_q_sensor); !st) return st;
      std::uint8_t accuracy;
      if (!r.read(accuracy)) return too_short(type, r.n);
      // Data type 2 is the magnetometer's correction quaternion, not the orientation.
      m.kind = data_type == 1 ? MessageKind::kRotation : MessageKind::kIgnored;
      return {};
    }
    case PacketType::kRotationAndAcceleration: {
      std::int16_t v[7];
      if (!r.read(m.sensor)) return too_short(type, r.n);
      for (std::int16_t& x : v)
        if (!r.read(x)) return too_short(type, r.n);
      constexpr float kQ15 = 1.0f / 32768.0f, kAcc = 1.0f / 128.0f;
      const Vec4f q(v[3] * kQ15, v[0] * kQ15, v[1] * kQ15, v[2] * kQ15);
      if (q.norm() < 0.5f)
        return Status::failure(ErrorKind::kValue, "slimevr packet 23: quaternion: expected a unit quaternion, got |q| = %g",
                               static_cast<double>(q.norm()));
      m.kind = MessageKind::kRotation;
      m.inertial_q_sensor = q.normalized();
      m.with_acceleration = true;
      m.acc_sensor = Vec3f(v[4] * kAcc, v[5] * kAcc, v[6] * kAcc);
      return {};
    }
    case PacketType::kAcceleration:
      m.kind = MessageKind::kAcceleration;
      if (Status st = read_vector_f32(r, type, m.acc_sensor); !st) return st;
      if (!r.read(m.sensor)) m.sensor = 0;  // owoTrack leaves it out
      return {};
    case PacketType::kHandshake: {
      m.kind = MessageKind::kHandshake;
      Handshake& h = m.handshake;
      std::int32_t unused;
      // Each field is optional: old firmware stops early (the SlimeVR server reads as far as it can).
      if (!r.read(h.board) || !r.read(h.imu) || !r.read(h.mcu)) return {};
      if (r.remaining() >= 12 && !(r.read(unused) && r.read(unused) && r.read(unused))) return {};
      if (!r.read(h.protocol_version)) return {};
      std::uint8_t length = 0;
      if (!r.read(length)) return {};
      if (r.remaining() < length) return too_short(type, r.n);
      const std::size_t kept = std::min<std::size_t>(length, h.firmware.size() - 1);
      for (std::size_t k = 0; k < kept; ++k) {
        const char c = static_cast<char>(r.p[r.at + k]);
        h.firmware[k] = c >= 32 && c < 127 ? c : '?';
        if (c == 0) break;
      }
      r.at += length;
      if (r.remaining() >= 6) {
        std::memcpy(h.mac.data(), r.p + r.at, 6);
        r.at += 6;
        h.has_mac = h.mac != std::array<std::uint8_t, 6>{};
      }
      return {};
    }
    case PacketType::kPingPong:
      m.kind = MessageKind::kPong;
      if (!r.read(m.ping_id)) return too_short(type, r.n);
      return {};
    case PacketType::kBatteryLevel: {
      m.kind = MessageKind::kBatteryLevel;
      float a, b;
      if (!r.read(a)) return too_short(type, r.n);
      if (r.read(b)) {
        m.battery_volts = a;
        m.battery_fraction = b;
      } else {
        m.battery_fraction = a;
      }
      if (!std::isfinite(m.battery_volts) || !std::isfinite(m.battery_fraction))
        return Status::failure(ErrorKind::kValue, "slimevr packet 12: battery: expected finite numbers");
      return {};
    }
    case PacketType::kSignalStrength:
      m.kind = MessageKind::kSignalStrength;
      if (!r.read(m.sensor) || !r.read(m.signal_dbm)) return too_short(type, r.n);
      return {};
    case PacketType::kSensorInfo:
      m.kind = MessageKind::kSensorInfo;
      if (!r.read(m.sensor) || !r.read(m.sensor_status)) return too_short(type, r.n);
      if (!r.read(m.sensor_type)) m.sensor_type = 0;
      return {};
    case PacketType::kFeatureFlags:
      m.kind = MessageKind::kFeatureFlags;
      return {};
    case PacketType::kSerial:
    case PacketType::kTap:
    case PacketType::kError:
    case PacketType::kMagnetometerAccuracy:
    case PacketType::kTemperature:
    case PacketType::kUserAction:
    case PacketType::kAcknowledgeConfigChange:
    case PacketType::kFlexData:
      m.kind = MessageKind::kIgnored;
      return {};
    case PacketType::kBundle:
    case PacketType::kBundleV2:
      return Status::failure(ErrorKind::kFormat, "slimevr packet %u: a bundle inside a bundle", type);
  }
  return Status::failure(ErrorKind::kFormat, "slimevr packet type %u: expected one of the SlimeVR tracker packets", type);
}

}  // namespace

Status parse_datagram(std::span<const std::uint8_t> bytes, Datagram& out) noexcept {
  out.count = 0;
  Reader r{bytes.data(), bytes.size()};
  if (!r.read(out.type) || !r.read(out.packet_number))
    return Status::failure(ErrorKind::kFormat, "slimevr datagram of %zu bytes: expected at least the %zu-byte header",
                           bytes.size(), kHeaderBytes);
  const bool v1 = out.type == static_cast<std::uint32_t>(PacketType::kBundle);
  const bool v2 = out.type == static_cast<std::uint32_t>(PacketType::kBundleV2);
  if (!v1 && !v2) {
    out.count = 1;
    return parse_payload(out.type, Reader{bytes.data() + r.at, r.remaining()}, out.messages[0]);
  }
  while (r.remaining() > 0) {
    std::size_t length = 0;
    if (v1) {
      std::uint16_t n16;
      if (!r.read(n16)) return Status::failure(ErrorKind::kFormat, "slimevr bundle: a length cut short");
      length = n16;
    } else {
      std::uint8_t n8;
      (void)r.read(n8);
      length = n8;
    }
    if (length == 0) continue;
    if (length > r.remaining())
      return Status::failure(ErrorKind::kFormat, "slimevr bundle: an entry of %zu bytes, only %zu left", length, r.remaining());
    if (out.count == kMaxMessages)
      return Status::failure(ErrorKind::kFormat, "slimevr bundle: expected at most %d packets", kMaxMessages);
    Reader inner{bytes.data() + r.at, length};
    std::uint32_t type = 0;
    if (v1) {
      if (!inner.read(type)) return Status::failure(ErrorKind::kFormat, "slimevr bundle: an entry without its type");
    } else {
      std::uint8_t t8;
      (void)inner.read(t8);
      type = t8;
    }
    if (Status st = parse_payload(type, Reader{inner.p + inner.at, inner.remaining()}, out.messages[out.count]); !st) return st;
    ++out.count;
    r.at += length;
  }
  if (out.count == 0) return Status::failure(ErrorKind::kFormat, "slimevr bundle: expected at least one packet, got none");
  return {};
}

std::size_t encode_handshake_reply(std::span<std::uint8_t> out) noexcept {
  if (out.size() < kHandshakeReplyBytes) return 0;
  std::memset(out.data(), 0, kHandshakeReplyBytes);
  out[0] = 3;
  static constexpr char kText[] = "Hey OVR =D 5";
  std::memcpy(out.data() + 1, kText, sizeof kText - 1);
  return kHandshakeReplyBytes;
}

std::size_t encode_heartbeat(std::span<std::uint8_t> out) noexcept {
  if (out.size() < kHeaderBytes) return 0;
  Writer w{out};
  w.write(kServerHeartbeat);
  w.write(std::uint64_t{0});
  return w.at;
}

std::size_t encode_ping(std::uint32_t ping_id, std::span<std::uint8_t> out) noexcept {
  if (out.size() < kHeaderBytes + 4) return 0;
  Writer w{out};
  w.write(static_cast<std::uint32_t>(PacketType::kPingPong));
  w.write(std::uint64_t{0});
  w.write(ping_id);
  return w.at;
}

std::size_t encode_sensor_info_ack(std::uint8_t sensor, std::uint8_t status, std::span<std::uint8_t> out) noexcept {
  if (out.size() < 6) return 0;
  Writer w{out};
  w.write(static_cast<std::uint32_t>(PacketType::kSensorInfo));
  w.write(sensor);
  w.write(status);
  return w.at;
}

std::size_t encode_feature_flags(std::span<std::uint8_t> out) noexcept {
  if (out.size() < kHeaderBytes + 1) return 0;
  Writer w{out};
  w.write(static_cast<std::uint32_t>(PacketType::kFeatureFlags));
  w.write(std::uint64_t{0});
  w.write(std::uint8_t{0});
  return w.at;
}

}  // namespace robustcap::live::slimevr
