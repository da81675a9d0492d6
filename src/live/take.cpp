#include "robustcap/live/take.h"

#include <algorithm>
#include <array>
#include <map>

#include "robustcap/base/error.h"

namespace robustcap::live {
namespace {

void append_sensor_frame(const fusion::SensorFrame& f, fusion::SensorRecording& r) {
  for (const Mat3f& R : f.camera_R_bone)
    for (int k = 0; k < 9; ++k) r.imu_ori.push_back(R(k / 3, k % 3));
  for (const Vec3f& a : f.acc_camera) r.imu_acc.insert(r.imu_acc.end(), {a.x(), a.y(), a.z()});
  for (const auto& kp : f.kp2d) r.kp2d.insert(r.kp2d.end(), kp.begin(), kp.end());
  ++r.frames;
}

template <typename T> void keep_range(std::vector<T>& v, std::size_t per_frame, int first, int end) {
  v = std::vector<T>(v.begin() + static_cast<std::ptrdiff_t>(per_frame * first), v.begin() + static_cast<std::ptrdiff_t>(per_frame * end));
}

}  // namespace

void append_pose(const PoseFrame& f, fusion::SequenceResult& r, const fusion::EstimatorOptions& thresholds) {
  r.pose.insert(r.pose.end(), f.local_rotations.begin(), f.local_rotations.end());
  r.p_camera_root.push_back(f.p_camera_root);
  r.confidence.push_back(f.confidence);
  r.contact.push_back(f.contact);
  r.regime.push_back(fusion::confidence_regime(f.confidence, thresholds));
  ++r.frames;
}

Take read_take(const Recording& recording, const fusion::MethodWeights& weights, const body::BodyModel& body) {
  Take take;
  take.header = recording.header;
  take.truncated = recording.truncated_tail;
  const fusion::EstimatorOptions thresholds =
      recording.header.live_estimator ? fusion::EstimatorOptions::live_values() : fusion::EstimatorOptions{};
  std::map<int, TakeSubject> subjects;
  auto subject = [&](int id) -> TakeSubject& {
    TakeSubject& s = subjects[id];
    if (s.sensors.source.empty()) {
      s.subject = id;
      s.sensors.source = (recording.header.name.empty() ? std::string("take") : recording.header.name) + " subject " +
                         std::to_string(id);
      s.sensors.first_frame = true;
    }
    return s;
  };
  take.replay = replay(recording, weights, body, [&](const PoseFrame& f, const LiveEngine& engine) {
    TakeSubject& s = subject(f.subject);
    append_sensor_frame(engine.sensor_frame(f.subject), s.sensors);
    const Vec3f g = engine.camera_gravity(f.subject);
    if (!s.sensors.gravity) s.sensors.gravity = g;
    else if (*s.sensors.gravity != g) s.gravity_changed = true;
  });
  // (Outputs a killed server did not get to write are not differences: replay counts only real ones.)
  if (take.replay.mismatches > 0)
    throw Error(ErrorKind::kValue, "take '" + recording.header.name + "': replayed with other weights than it was recorded with ('" +
                                       recording.header.weights + "'): " + std::to_string(take.replay.mismatches) +
                                       " of " + std::to_string(take.replay.recorded_outputs) +
                                       " poses differ; pass the take's weights");
  // The intrinsics image-normalised keypoints came with (the inputs again: the replay converted them).
  Packet packet;
  for (const auto& rec : recording.records)
    if (rec.kind == RecordKind::kInput && parse_packet(rec.payload, packet) && packet.has_camera_K) {
      TakeSubject& s = subject(packet.subject);
      s.has_camera_K = true;
      s.camera_K = packet.camera_K;
      s.image_size_px = packet.image_size_px;
    }
  PoseFrame f;
  for (const auto& rec : recording.records) {
    if (rec.kind != RecordKind::kOutput) continue;
    deserialize_pose_frame(std::span<const std::uint8_t, kPoseFrameBytes>(rec.payload.data(), kPoseFrameBytes), f);
    TakeSubject& s = subject(f.subject);
    append_pose(f, s.live, thresholds);
    s.t_ns.push_back(f.t_ns);
  }
  for (auto& [id, s] : subjects) {
    // A killed server may have written an input's record but not its output's: both end together.
    const int frames = std::min(s.sensors.frames, s.live.frames);
    if (frames == 0) continue;
    take.subjects.push_back(cut_take(s, 0, frames));
  }
  return take;
}

TakeSubject cut_take(const TakeSubject& s, int first, int end) {
  const int frames = std::min(s.sensors.frames, s.live.frames);
  first = std::clamp(first, 0, frames);
  end = std::clamp(end, first, frames);
  TakeSubject out = s;
  keep_range(out.sensors.imu_ori, body::kNumImus * 9, first, end);
  keep_range(out.sensors.imu_acc, body::kNumImus * 3, first, end);
  keep_range(out.sensors.kp2d, body::kNumLandmarks * 3, first, end);
  out.sensors.frames = end - first;
  keep_range(out.live.pose, body::kNumJoints, first, end);
  keep_range(out.live.p_camera_root, 1, first, end);
  keep_range(out.live.confidence, 1, first, end);
  keep_range(out.live.contact, 1, first, end);
  keep_range(out.live.regime, 1, first, end);
  out.live.frames = end - first;
  keep_range(out.t_ns, 1, first, end);
  return out;
}

TakeSummary summarize_take(const std::filesystem::path& path) {
  return summarize_take(read_recording(path), path.stem().string());
}

TakeSummary summarize_take(const Recording& rec, const std::string& name) {
  TakeSummary s;
  s.name = rec.header.name.empty() ? name : rec.header.name;
  s.started_utc = rec.header.started_utc;
  s.weights = rec.header.weights;
  s.calibrated = rec.header.calibration.has_value();
  s.truncated = rec.truncated_tail;
  std::map<int, std::uint64_t> poses;
  Packet p;
  PoseFrame f;
  for (const auto& r : rec.records) {
    if (r.kind == RecordKind::kOutput) {
      deserialize_pose_frame(std::span<const std::uint8_t, kPoseFrameBytes>(r.payload.data(), kPoseFrameBytes), f);
      ++poses[f.subject];
      ++s.poses;
      continue;
    }
    if (!parse_packet(r.payload, p)) continue;
    switch (p.type) {
      case PacketType::kImu:
        ++s.imu_packets;
        (p.imu.kind == ImuFrameKind::kInertial ? s.inertial : s.camera_frame_imus) = true;
        break;
      case PacketType::kKeypoints: ++s.keypoint_packets; break;
      case PacketType::kSession: ++s.session_packets; break;
      case PacketType::kAuthorsFrame:
        ++s.authors_packets;
        s.camera_frame_imus = true;
        break;
    }
    if (p.type == PacketType::kKeypoints || p.type == PacketType::kAuthorsFrame)
      for (const auto& kp : p.keypoints) s.vision = s.vision || kp[2] > 0.0f;
  }
  std::uint64_t longest = 0;
  for (const auto& [id, n] : poses) {
    s.subjects.push_back(id);
    longest = std::max(longest, n);
  }
  s.duration_s = static_cast<double>(longest) / fusion::kNetworkFps;
  return s;
}

}  // namespace robustcap::live
