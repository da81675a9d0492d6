#pragma once
// Sensor packets of `robustcap serve` (UDP datagrams or WebSocket messages), parsed without
// exceptions into fixed-size structs. Three encodings, told apart by the first bytes:
//
// 1. Compact binary (little-endian), starts with the magic "RCP1":
//      off  0  char[4] "RCP1"
//      off  4  u8      type: 1 = IMU frame, 2 = keypoint frame, 3 = session (camera_R_model)
//      off  5  u8      flags: IMU frames: bit 0 set = inertial readings (calibration applied by the
//                      server), clear = camera-frame readings (camera_R_bone, acc_camera)
//      off  6  u16     subject id
//      off  8  u32     sequence number (per sender and type; for messages and replay checks only)
//      off 12  i64     t_ns: sender timestamp, integer nanoseconds
//      off 20  payload:
//        IMU:       u8 present mask (bit i = IMU i sent a reading), u8[3] zero, then per IMU (IMU order
//                   of skeleton.h, root IMU last): camera frame: 9 f32 camera_R_bone row-major,
//                   3 f32 acc_camera (m/s^2), 288 bytes; inertial: 4 f32 quaternion (w, x, y, z)
//                   sensor -> inertial, 3 f32 free acceleration in the inertial frame, 168 bytes.
//        keypoints: 33 x (f32 x, f32 y, f32 visibility): MediaPipe landmarks on the z = 1 plane
//                   (K^-1 applied), visibility in [0, 1]; 396 bytes.
//        session:   9 f32 camera_R_model row-major (gravity = camera_R_model (0, -1, 0)); 36 bytes.
//    Sizes are exact: 312, 192, 416, 56 bytes.
// 2. JSON text, starts with '{':
//      {"type":"imu","subject":0,"seq":7,"t_ns":123,"frame":"camera",
//       "R":[[9 numbers] x6],"acc":[[3] x6]}                     (or "frame":"inertial","quat":[[w,x,y,z] x6])
//       an IMU that sent nothing is null in "R"/"quat" and "acc";
//      {"type":"keypoints","subject":0,"seq":3,"t_ns":123,"landmarks":[[x,y,visibility] x33],
//       "space":"plane"}       or "space":"normalized" with "K":[[fx,0,cx],[0,fy,cy],[0,0,1]] and
//       "image_size":[w,h]: MediaPipe's image-normalised x, y (what the capture page sends);
//      {"type":"session","subject":0,"camera_R_model":[[3],[3],[3]]}.
// 3. The authors' ASCII datagram of spec §10.5, `UV # ORI # ACC # RCM` (33x3, 6x3x3, 6x3, 3x3 decimal
//    floats, comma-separated): subject 0; the server takes RCM from the first one only, as the
//    authors' server did, and each later one as one IMU frame plus its keypoints.
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "robustcap/base/status.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/live/calibration.h"
#include "robustcap/math/filled.h"

namespace robustcap::live {

enum class PacketType : std::uint8_t { kImu = 1, kKeypoints = 2, kSession = 3, kAuthorsFrame = 4 };
enum class ImuFrameKind : std::uint8_t { kCamera = 0, kInertial = 1 };

inline constexpr std::array<char, 4> kBinaryMagic = {'R', 'C', 'P', '1'};
inline constexpr std::size_t kBinaryHeaderBytes = 20;
inline constexpr std::size_t kBinaryImuCameraBytes = kBinaryHeaderBytes + 4 + 6 * 12 * 4;   // 312
inline constexpr std::size_t kBinaryImuInertialBytes = kBinaryHeaderBytes + 4 + 6 * 7 * 4;  // 192
inline constexpr std::size_t kBinaryKeypointBytes = kBinaryHeaderBytes + 33 * 3 * 4;        // 416
inline constexpr std::size_t kBinarySessionBytes = kBinaryHeaderBytes + 9 * 4;              // 56

struct ImuPacket {
  ImuFrameKind kind = ImuFrameKind::kCamera;
  std::array<bool, body::kNumImus> present{};
  std::array<Mat3f, body::kNumImus> camera_R_bone = math::identity_matrices<body::kNumImus>();  // kCamera
  std::array<Vec3f, body::kNumImus> acc_camera = math::zero_vectors<body::kNumImus>();  // kCamera, m/s^2
  RawImuFrame raw;                                    // kInertial (raw.present mirrors `present`)
};

using Keypoints = std::array<std::array<float, 3>, body::kNumLandmarks>;  // x, y (z = 1 plane), visibility

// One parsed packet. Fixed size: parsing into it allocates nothing (the JSON encoding: after the
// first JSON packet on a thread, which sizes that thread's parser).
struct Packet {
  PacketType type = PacketType::kImu;
  std::uint16_t subject = 0;
  std::uint32_t sequence = 0;
  std::int64_t t_ns = 0;
  ImuPacket imu;                        // kImu, kAuthorsFrame (camera frame)
  Keypoints keypoints{};                // kKeypoints, kAuthorsFrame
  Mat3f camera_R_model = Mat3f::Identity();  // kSession, kAuthorsFrame (RCM field)
  // kKeypoints sent image-normalised (JSON "space":"normalized"): the sender's intrinsics and image
  // size, with which the parser put them on the z = 1 plane (a take's sensor file keeps them).
  // has_camera_K is false for every other packet.
  bool has_camera_K = false;
  Mat3f camera_K = Mat3f::Identity();
  std::array<float, 2> image_size_px{};
};

// Parses one datagram or message. Failures: kFormat (not any of the encodings, wrong size, syntax),
// kValue (non-finite number, visibility outside [0, 1], a rotation that is not one, a bad
// quaternion), naming the field: "imu 3 R: expected a rotation matrix (|R^T R - I| and |det - 1| <=
// 0.001), got 0.41, det 1.2" (the tolerance is fusion::kRotationTolerance). Never throws.
Status parse_packet(std::span<const std::uint8_t> bytes, Packet& out) noexcept;

// Binary encoders (what `robustcap simulate` sends); return the bytes written, or 0 when `out` is
// too small. An absent IMU is written as zeros with its present bit clear.
std::size_t encode_imu_binary(const Packet& packet, std::span<std::uint8_t> out) noexcept;
std::size_t encode_keypoints_binary(const Packet& packet, std::span<std::uint8_t> out) noexcept;
std::size_t encode_session_binary(const Packet& packet, std::span<std::uint8_t> out) noexcept;
// JSON encoders of the same packets (floats written with 9 significant digits: exact round trip).
std::string encode_imu_json(const Packet& packet);
std::string encode_keypoints_json(const Packet& packet);
std::string encode_session_json(const Packet& packet);
// The authors' ASCII datagram (camera-frame IMU fields, keypoints, RCM), floats with 9 digits.
std::string encode_authors_ascii(const Packet& packet);

}  // namespace robustcap::live
