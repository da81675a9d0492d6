#pragma once
// A simulated rig: a synthetic sensor sequence (synth layer) streamed as the server's packets,
// IMU frames at the sequence's 60 Hz and keypoint frames every `keypoint_every` frames (30 Hz), with
// optional packet loss, jitter and sensor dropout. What `robustcap simulate` runs.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/live/packets.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::live {

enum class RigFormat : std::uint8_t { kBinary, kJson, kAuthors };
std::string_view to_string(RigFormat format) noexcept;  // "binary", "json", "authors"
bool parse_rig_format(std::string_view text, RigFormat& format) noexcept;

struct SensorDropout {
  int imu = 0;          // IMU index (skeleton.h order)
  int first_frame = 0;  // first frame without readings
  int end_frame = 0;    // one past the last
};
// "3:120-180" (IMU 3, frames 120..179); throws robustcap::Error(kFormat) naming the text.
SensorDropout parse_sensor_dropout(std::string_view text);

struct RigOptions {
  RigFormat format = RigFormat::kBinary;  // packet encoding (packets.h)
  std::uint16_t subject = 0;              // subject id in every packet
  int keypoint_every = 2;                 // a keypoint packet every n IMU frames (60 / 2 = 30 Hz)
  double loss = 0.0;                      // probability that a packet is not sent
  double jitter_ms = 0.0;                 // each frame's packets are sent up to this late (uniform)
  std::vector<SensorDropout> dropouts;    // IMUs absent for frame ranges (the server holds them)
  bool realtime = true;                   // pace at the sequence's rate; false: as fast as allowed
  int fast_gap_us = 200;                  // pause between frames when not realtime (receiver keeps up)
  std::uint64_t seed = 1;                 // loss and jitter draws
  void validate(int frames) const;        // throws robustcap::Error(kValue) naming the field
};

struct RigReport {
  int frames = 0;
  std::uint64_t imu_packets = 0, keypoint_packets = 0, session_packets = 0, lost = 0;
};

// Frame t of `sequence` into `p`: its 33 keypoints, the six IMUs (camera frame, all present) and
// camera_R_model = the sequence's camera_R_world, with sequence number t. The type, subject and
// timestamp are left as they are. Does not allocate.
void fill_frame_packet(const synth::SensorSequence& sequence, int t, Packet& p) noexcept;

// What the server sees when nothing is lost: keypoints held between camera frames, dropped-out
// IMUs holding their last reading. `robustcap run` on this sequence is the reference for the server.
synth::SensorSequence streamed_sequence(const synth::SensorSequence& sequence, const RigOptions& options);

// Sends the sequence to host:port over UDP (a session packet first with camera_R_model =
// camera_R_world, then the frames). Throws robustcap::Error(kIo/kValue) for a bad address.
RigReport stream_sequence(const synth::SensorSequence& sequence, const RigOptions& options, const std::string& host,
                          int port);

}  // namespace robustcap::live
