#pragma once
// The UDP protocol between SlimeVR trackers and the SlimeVR server, with robustcap in the server's
// place (`serve --slimevr-port`, docs/sensors.md). Facts from the public sources: the tracker
// firmware SlimeVR/SlimeVR-Tracker-ESP (src/network/connection.cpp, packets.h) and the server
// SlimeVR/SlimeVR-Server (tracking/trackers/udp/UDPProtocolParser.kt, UDPPacket.kt,
// TrackersUDPServer.kt). Parsing only: no sockets, no allocation, never throws.
//
// Every datagram is big-endian. Tracker -> server: a 12-byte header, u32 packet type and u64 packet
// number (counting up per tracker from the handshake; the server drops one not above the last),
// then the payload of the type:
//    0 heartbeat           (nothing; the tracker's answer to the server's heartbeat)
//    1 rotation            f32 x, y, z, w                         (old firmware: sensor 0)
//    3 handshake           i32 board, i32 imu, i32 mcu, 3 x i32 unused, i32 protocol version,
//                          u8 n + n chars firmware version, u8[6] MAC, then more fields we skip.
//                          Every field is optional (old firmware sends fewer); the packet number is 0
//    4 acceleration        f32 x, y, z (m/s^2, sensor frame, gravity removed), u8 sensor (optional)
//   10 ping/pong           u32 ping id (the tracker echoes the server's ping datagram whole)
//   11 serial, 13 tap, 14 error, 18 magnetometer accuracy, 20 temperature, 21 user action,
//   24 config-change acknowledgement, 26 flex data: understood and not used (kIgnored)
//   12 battery level       f32 volts, f32 fraction 0..1 (older firmware: one f32, the fraction)
//   15 sensor info         u8 sensor, u8 status (0 offline, 1 ok, 2 error), u8 IMU type, then
//                          optional u16 config, u8 rest calibration done, u8 position, u8 data type
//   16 rotation 2          f32 x, y, z, w                         (old firmware: sensor 1)
//   17 rotation data       u8 sensor, u8 data type (1 normal, 2 magnetometer correction),
//                          f32 x, y, z, w, u8 accuracy
//   19 signal strength     u8 sensor (255 = the whole tracker), i8 dBm
//   22 feature flags       the tracker's feature bits (the server answers with its own)
//   23 rotation + accel    u8 sensor, i16 x, y, z, w (Q15), i16 ax, ay, az (1/128 m/s^2)
//  100 bundle              repeated u16 length + an inner packet (u32 type, payload; no number)
//  101 bundle v2           repeated u8 length + an inner packet (u8 type, payload)
// Server -> tracker: the handshake reply (u8 3, "Hey OVR =D 5", zero-padded to 64 bytes; the firmware
// compares the 12 characters after the first byte), heartbeat (u32 1, u64 0), ping (u32 10, u64 0,
// u32 id), sensor-info acknowledgement (u32 15, u8 sensor, u8 status: no packet number; the
// firmware needs >= 6 bytes and stops re-sending that sensor's info), feature flags (u32 22, u64 0,
// the flag bytes).
//
// The quaternion (x, y, z, w on the wire, here w, x, y, z) turns sensor coordinates into the
// tracker's own inertial frame: the firmware's fusion (VQF, Mahony, or the BNO08x's on-chip) keeps a
// Z-up earth frame with a heading of its own, which the SlimeVR server turns to Y up
// (AXES_OFFSET); robustcap keeps it as it is: calibration (spec §10.4) finds each rig's inertial
// frame. The acceleration packet is linear acceleration: the firmware subtracts gravity, rotated
// into the sensor frame by the same quaternion, from the accelerometer reading (m/s^2).
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "robustcap/base/status.h"
#include "robustcap/math/rotation.h"

namespace robustcap::live::slimevr {

using math::Vec3f;
using math::Vec4f;

inline constexpr int kDefaultPort = 6969;
inline constexpr std::size_t kHeaderBytes = 12;
inline constexpr std::size_t kHandshakeReplyBytes = 64;
inline constexpr std::uint8_t kWholeTracker = 255;  // sensor id of tracker-wide packets
// Protocol versions below this announce no sensor info: their sensor 0 exists from the handshake
// (as the SlimeVR server does).
inline constexpr std::int32_t kFirstProtocolWithSensorInfo = 9;

// Packet types, tracker -> server.
enum class PacketType : std::uint32_t {
  kHeartbeat = 0,
  kRotation = 1,
  kHandshake = 3,
  kAcceleration = 4,
  kPingPong = 10,
  kSerial = 11,
  kBatteryLevel = 12,
  kTap = 13,
  kError = 14,
  kSensorInfo = 15,
  kRotation2 = 16,
  kRotationData = 17,
  kMagnetometerAccuracy = 18,
  kSignalStrength = 19,
  kTemperature = 20,
  kUserAction = 21,
  kFeatureFlags = 22,
  kRotationAndAcceleration = 23,
  kAcknowledgeConfigChange = 24,
  kFlexData = 26,
  kBundle = 100,
  kBundleV2 = 101,
};
// Server -> tracker types that differ from the tracker's: the server's heartbeat is 1.
inline constexpr std::uint32_t kServerHeartbeat = 1;

// What one (inner) packet says, by kind.
enum class MessageKind : std::uint8_t {
  kHeartbeat,
  kHandshake,
  kRotation,              // orientation; with_acceleration when packet 23 carried one
  kAcceleration,          // acceleration alone (packet 4), for the sensor's newest rotation
  kPong,
  kBatteryLevel,
  kSignalStrength,
  kSensorInfo,
  kFeatureFlags,
  kIgnored,               // a known type robustcap does not use (serial, tap, correction data, ...)
};

struct Handshake {
  std::int32_t board = 0, imu = 0, mcu = 0;
  std::int32_t protocol_version = 0;  // 0 when not sent
  std::array<char, 64> firmware{};    // NUL-terminated, truncated
  std::array<std::uint8_t, 6> mac{};
  bool has_mac = false;               // false when absent or all zero
};

struct Message {
  MessageKind kind = MessageKind::kIgnored;
  std::uint32_t type = 0;             // the packet type it came from
  std::uint8_t sensor = 0;
  Vec4f inertial_q_sensor = Vec4f(1, 0, 0, 0);  // kRotation: unit (w, x, y, z), sensor -> inertial
  bool with_acceleration = false;
  Vec3f acc_sensor = Vec3f::Zero();   // kAcceleration, or kRotation with_acceleration: m/s^2, sensor frame
  float battery_volts = 0;            // kBatteryLevel (0 when not sent)
  float battery_fraction = 0;         // kBatteryLevel, 0..1
  std::int8_t signal_dbm = 0;         // kSignalStrength
  std::uint8_t sensor_status = 0;     // kSensorInfo: 0 offline, 1 ok, 2 error
  std::uint8_t sensor_type = 0;       // kSensorInfo: the firmware's IMU type id
  std::uint32_t ping_id = 0;          // kPong
  Handshake handshake;                // kHandshake
};

// One datagram: its header and up to kMaxMessages messages (one, or a bundle's).
inline constexpr int kMaxMessages = 32;
struct Datagram {
  std::uint32_t type = 0;
  std::uint64_t packet_number = 0;
  int count = 0;
  std::array<Message, kMaxMessages> messages;
};

// Parses one datagram from a tracker. Failures: kFormat (shorter than its type needs, an unknown
// type, a bundle entry running past the end, a bundle of none or more than kMaxMessages), kValue (a
// non-finite number, a zero or non-unit quaternion: |q| outside 1 +- 0.1 for the f32 packets; the
// Q15 form is normalised). One bad packet inside a bundle fails the whole datagram. Never throws or
// allocates.
Status parse_datagram(std::span<const std::uint8_t> bytes, Datagram& out) noexcept;

// Server -> tracker datagrams; each returns the bytes written, 0 when `out` is too small.
std::size_t encode_handshake_reply(std::span<std::uint8_t> out) noexcept;                 // 64 bytes
std::size_t encode_heartbeat(std::span<std::uint8_t> out) noexcept;                       // 12 bytes
std::size_t encode_ping(std::uint32_t ping_id, std::span<std::uint8_t> out) noexcept;     // 16 bytes
std::size_t encode_sensor_info_ack(std::uint8_t sensor, std::uint8_t status, std::span<std::uint8_t> out) noexcept;  // 6
// Feature flags with every bit clear (13 bytes: the firmware needs at least one flag byte). In
// particular no bundle support: the firmware then sends one datagram per packet.
std::size_t encode_feature_flags(std::span<std::uint8_t> out) noexcept;

}  // namespace robustcap::live::slimevr
