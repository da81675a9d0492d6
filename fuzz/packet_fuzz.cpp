// Fuzz target: live packets (binary, JSON, the authors' ASCII) as they arrive from the network.
// Properties: parse_packet never crashes or throws; a rejection has a message; an accepted IMU,
// keypoint or session packet passes the same checks again after a round trip through the binary
// encoding and comes back with the same fields.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "robustcap/live/packets.h"

namespace {

using namespace robustcap;
using namespace robustcap::live;

[[noreturn]] void fail(const char* what) {
  std::fprintf(stderr, "packet_fuzz: %s\n", what);
  std::abort();
}

bool same_bits(const void* a, const void* b, std::size_t n) { return std::memcmp(a, b, n) == 0; }

void check_round_trip(const Packet& p) {
  std::uint8_t buffer[1024];
  std::size_t n = 0;
  switch (p.type) {
    case PacketType::kImu: n = encode_imu_binary(p, buffer); break;
    case PacketType::kKeypoints: n = encode_keypoints_binary(p, buffer); break;
    case PacketType::kSession: n = encode_session_binary(p, buffer); break;
    case PacketType::kAuthorsFrame: return;  // no binary form of its own
    default: fail("accepted a packet of unknown type");
  }
  if (n == 0) fail("an accepted packet does not encode");
  Packet q;
  const Status st = parse_packet({buffer, n}, q);
  if (!st) {
    std::fprintf(stderr, "packet_fuzz: re-parse failed: %s\n", st.message().data());
    std::abort();
  }
  if (q.type != p.type || q.subject != p.subject || q.sequence != p.sequence || q.t_ns != p.t_ns)
    fail("header changed in the round trip");
  if (p.type == PacketType::kKeypoints && !same_bits(&p.keypoints, &q.keypoints, sizeof p.keypoints))
    fail("keypoints changed in the round trip");
  if (p.type == PacketType::kSession && !same_bits(p.camera_R_model.data(), q.camera_R_model.data(), 9 * sizeof(float)))
    fail("camera_R_model changed in the round trip");
  if (p.type == PacketType::kImu) {
    if (q.imu.kind != p.imu.kind || q.imu.present != p.imu.present) fail("IMU kind or presence changed in the round trip");
    for (int i = 0; i < body::kNumImus; ++i) {
      if (!p.imu.present[i]) continue;
      const bool same = p.imu.kind == ImuFrameKind::kCamera
                            ? same_bits(p.imu.camera_R_bone[i].data(), q.imu.camera_R_bone[i].data(), 9 * sizeof(float)) &&
                                  same_bits(p.imu.acc_camera[i].data(), q.imu.acc_camera[i].data(), 3 * sizeof(float))
                            : same_bits(p.imu.raw.inertial_q_sensor[i].data(), q.imu.raw.inertial_q_sensor[i].data(),
                                        4 * sizeof(float)) &&
                                  same_bits(p.imu.raw.acc_inertial[i].data(), q.imu.raw.acc_inertial[i].data(), 3 * sizeof(float));
      if (!same) fail("IMU values changed in the round trip");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Packet packet;
  const Status st = parse_packet({data, size}, packet);
  if (!st) {
    if (st.message().empty()) fail("a rejection without a message");
    return 0;
  }
  check_round_trip(packet);
  return 0;
}
