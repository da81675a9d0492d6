#include "robustcap/live/simulated_rig.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <random>
#include <thread>

#include "robustcap/base/error.h"
#include "robustcap/live/packets.h"

namespace robustcap::live {
namespace {

bool dropped_out(const RigOptions& o, int imu, int t) {
  for (const SensorDropout& d : o.dropouts)
    if (d.imu == imu && t >= d.first_frame && t < d.end_frame) return true;
  return false;
}

}  // namespace

std::string_view to_string(RigFormat f) noexcept {
  return f == RigFormat::kBinary ? "binary" : f == RigFormat::kJson ? "json" : "authors";
}

bool parse_rig_format(std::string_view t, RigFormat& f) noexcept {
  if (t == "binary") f = RigFormat::kBinary;
  else if (t == "json") f = RigFormat::kJson;
  else if (t == "authors") f = RigFormat::kAuthors;
  else return false;
  return true;
}

SensorDropout parse_sensor_dropout(std::string_view text) {
  const std::string s(text);
  SensorDropout d;
  char tail = 0;
  if (std::sscanf(s.c_str(), "%d:%d-%d%c", &d.imu, &d.first_frame, &d.end_frame, &tail) != 3)
    throw Error(ErrorKind::kFormat, "--dropout '" + s + "': expected IMU:FIRST-END (e.g. 3:120-180)");
  if (d.imu < 0 || d.imu >= body::kNumImus || d.first_frame < 0 || d.end_frame <= d.first_frame)
    throw Error(ErrorKind::kValue, "--dropout '" + s + "': expected IMU 0..5 and END > FIRST >= 0");
  return d;
}

void RigOptions::validate(int frames) const {
  if (keypoint_every < 1) throw Error(ErrorKind::kValue, "RigOptions.keypoint_every: expected >= 1, got " + std::to_string(keypoint_every));
  if (!(loss >= 0 && loss < 1)) throw Error(ErrorKind::kValue, "--loss: expected 0 <= loss < 1, got " + std::to_string(loss));
  if (!(jitter_ms >= 0 && jitter_ms <= 1000))
    throw Error(ErrorKind::kValue, "--jitter-ms: expected 0..1000, got " + std::to_string(jitter_ms));
  if (fast_gap_us < 0) throw Error(ErrorKind::kValue, "RigOptions.fast_gap_us: expected >= 0");
  for (const SensorDropout& d : dropouts) {
    if (d.imu < 0 || d.imu >= body::kNumImus || d.first_frame < 0 || d.end_frame <= d.first_frame)
      throw Error(ErrorKind::kValue, "--dropout: expected IMU 0..5 and END > FIRST >= 0");
    if (d.first_frame == 0)
      throw Error(ErrorKind::kValue, "--dropout " + std::to_string(d.imu) +
                                         ": expected FIRST >= 1 (the server needs one reading of every IMU to hold)");
    if (d.end_frame > frames)
      throw Error(ErrorKind::kValue, "--dropout " + std::to_string(d.imu) + ": ends at frame " + std::to_string(d.end_frame) +
                                         ", expected <= " + std::to_string(frames) + " (the clip's length)");
  }
}

synth::SensorSequence streamed_sequence(const synth::SensorSequence& in, const RigOptions& o) {
  synth::SensorSequence s = in;
  for (int t = 0; t < s.frames; ++t) {
    const int held = o.format == RigFormat::kAuthors ? t : t - t % o.keypoint_every;
    for (int n = 0; n < body::kNumLandmarks; ++n) s.kp2d[t * 33 + n] = in.kp2d[held * 33 + n];
    for (int i = 0; i < body::kNumImus; ++i)
      if (t > 0 && dropped_out(o, i, t)) {
        s.imu_ori[t * 6 + i] = s.imu_ori[(t - 1) * 6 + i];
        s.imu_acc[t * 6 + i] = s.imu_acc[(t - 1) * 6 + i];
      }
  }
  return s;
}

void fill_frame_packet(const synth::SensorSequence& sequence, int t, Packet& p) noexcept {
  for (int n = 0; n < body::kNumLandmarks; ++n) {
    const Vec3f& k = sequence.kp2d[t * body::kNumLandmarks + n];
    p.keypoints[n] = {k.x(), k.y(), k.z()};
  }
  p.imu.kind = ImuFrameKind::kCamera;
  p.imu.present.fill(true);
  for (int i = 0; i < body::kNumImus; ++i) {
    p.imu.camera_R_bone[i] = sequence.imu_ori[t * body::kNumImus + i];
    p.imu.acc_camera[i] = sequence.imu_acc[t * body::kNumImus + i];
  }
  p.camera_R_model = sequence.camera.camera_R_world;
  p.sequence = static_cast<std::uint32_t>(t);
}

RigReport stream_sequence(const synth::SensorSequence& seq, const RigOptions& o, const std::string& host, int port) {
  o.validate(seq.frames);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<std::uint16_t>(port));
  if (port < 1 || port > 65535 || ::inet_pton(AF_INET, host.c_str(), &to.sin_addr) != 1)
    throw Error(ErrorKind::kValue, "--to: expected IPV4:PORT, got '" + host + ":" + std::to_string(port) + "'");
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw Error(ErrorKind::kIo, "simulate: cannot open a UDP socket");
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  RigReport report;
  report.frames = seq.frames;
  std::vector<std::uint8_t> buf(1024);
  std::string text;
  const auto send = [&](const std::uint8_t* data, std::size_t n) {
    if (o.loss > 0 && u(rng) < o.loss) {
      ++report.lost;
      return;
    }
    ::sendto(fd, data, n, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  };
  const auto send_text = [&](const std::string& s) { send(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()); };
  const auto clock_start = std::chrono::steady_clock::now();
  const std::int64_t t0_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                 std::chrono::system_clock::now().time_since_epoch()).count();
  Packet p;
  p.subject = o.subject;
  p.camera_R_model = seq.camera.camera_R_world;
  p.t_ns = t0_ns;
  if (o.format != RigFormat::kAuthors) {
    // The session packet: the camera extrinsic, hence gravity. Sent twice: a lost one would leave
    // the server on its default gravity.
    for (int k = 0; k < 2; ++k) {
      if (o.format == RigFormat::kBinary) send(buf.data(), encode_session_binary(p, buf));
      else send_text(encode_session_json(p));
      ++report.session_packets;
    }
  }
  const double dt_s = 1.0 / seq.fps;
  for (int t = 0; t < seq.frames; ++t) {
    if (o.realtime) {
      double delay_s = t * dt_s;
      if (o.jitter_ms > 0) delay_s += u(rng) * o.jitter_ms * 1e-3;
      std::this_thread::sleep_until(clock_start + std::chrono::duration<double>(delay_s));
    } else if (o.fast_gap_us > 0 && t > 0) {
      std::this_thread::sleep_for(std::chrono::microseconds(o.fast_gap_us));
    }
    p.t_ns = t0_ns + static_cast<std::int64_t>(std::llround(t * dt_s * 1e9));
    fill_frame_packet(seq, t, p);
    for (int i = 0; i < body::kNumImus; ++i) p.imu.present[i] = !(t > 0 && dropped_out(o, i, t));
    if (o.format == RigFormat::kAuthors) {
      // The authors' server takes R_CM from the first datagram and drops the rest of it: frame 0
      // goes twice so that it is also processed.
      if (t == 0) send_text(encode_authors_ascii(p));
      send_text(encode_authors_ascii(p));
      ++report.imu_packets;
      continue;
    }
    p.sequence = static_cast<std::uint32_t>(t);
    if (t % o.keypoint_every == 0) {
      p.sequence = static_cast<std::uint32_t>(t / o.keypoint_every);
      if (o.format == RigFormat::kBinary) send(buf.data(), encode_keypoints_binary(p, buf));
      else send_text(encode_keypoints_json(p));
      ++report.keypoint_packets;
    }
    p.sequence = static_cast<std::uint32_t>(t);
    if (o.format == RigFormat::kBinary) send(buf.data(), encode_imu_binary(p, buf));
    else send_text(encode_imu_json(p));
    ++report.imu_packets;
  }
  ::close(fd);
  return report;
}

}  // namespace robustcap::live
