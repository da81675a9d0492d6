#include "robustcap/live/recording.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <type_traits>

#include "robustcap/base/error.h"
#include "robustcap/base/little_endian.h"

namespace robustcap::live {
namespace {

constexpr char kMagic[8] = {'R', 'C', 'A', 'P', 'R', 'E', 'C', '1'};

}  // namespace

nlohmann::json recording_header_json(const RecordingHeader& h) {
  return {{"format", "robustcap-recording"},
          {"version", 1},
          {"weights", h.weights},
          {"estimator", h.live_estimator ? "live" : "paper"},
          {"max_subjects", h.max_subjects},
          {"calibration", h.calibration ? calibration_to_json(*h.calibration) : nlohmann::json(nullptr)},
          {"name", h.name},
          {"started_utc", h.started_utc}};
}

RecordingWriter::RecordingWriter(const std::filesystem::path& path, const RecordingHeader& header,
                                 std::size_t max_payload_bytes)
    : buffer_(max_payload_bytes + kPoseFrameBytes + 5) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error(ErrorKind::kIo, path.string() + ": cannot create the recording: " + std::strerror(errno));
  const std::string json = recording_header_json(header).dump();
  std::vector<std::uint8_t> head(12 + json.size());
  std::memcpy(head.data(), kMagic, 8);
  store_le<std::uint32_t>(head.data() + 8, static_cast<std::uint32_t>(json.size()));
  std::memcpy(head.data() + 12, json.data(), json.size());
  if (::write(fd_, head.data(), head.size()) != static_cast<ssize_t>(head.size())) {
    ::close(fd_);
    throw Error(ErrorKind::kIo, path.string() + ": cannot write the recording header");
  }
}

RecordingWriter::~RecordingWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void RecordingWriter::write_record(RecordKind kind, std::span<const std::uint8_t> payload) noexcept {
  if (payload.size() + 5 > buffer_.size()) {
    ++write_errors_;
    return;
  }
  store_le<std::uint32_t>(buffer_.data(), static_cast<std::uint32_t>(payload.size() + 1));
  buffer_[4] = static_cast<std::uint8_t>(kind);
  std::memcpy(buffer_.data() + 5, payload.data(), payload.size());
  // One write per record: the kernel has it once write() returns, whatever happens to the process.
  const std::size_t n = payload.size() + 5;
  if (::write(fd_, buffer_.data(), n) != static_cast<ssize_t>(n)) ++write_errors_;
}

void RecordingWriter::write_input(std::span<const std::uint8_t> packet) noexcept { write_record(RecordKind::kInput, packet); }

void RecordingWriter::write_output(const PoseFrame& frame) noexcept {
  std::array<std::uint8_t, kPoseFrameBytes> bytes;
  serialize_pose_frame(frame, bytes);
  write_record(RecordKind::kOutput, bytes);
}

Recording read_recording(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(ErrorKind::kIo, path.string() + ": cannot open");
  const std::vector<std::uint8_t> data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return parse_recording(data, path.filename().string());
}

namespace {

// A header field of the expected JSON type, else the default; another type is an error naming it.
template <typename T>
T header_field(const nlohmann::json& h, const char* key, T fallback, const std::string& src) {
  if (!h.contains(key) || h[key].is_null()) return fallback;
  const nlohmann::json& v = h[key];
  const bool ok = std::is_same_v<T, std::string> ? v.is_string() : std::is_same_v<T, int> ? v.is_number_integer() : false;
  if (!ok) throw Error(ErrorKind::kFormat, src + ": header " + key + ": expected " +
                                               (std::is_same_v<T, std::string> ? "a string" : "an integer") + ", got " + v.dump());
  return v.get<T>();
}

}  // namespace

Recording parse_recording(std::span<const std::uint8_t> data, std::string_view source) {
  const std::string src(source);
  if (data.size() < 12 || std::memcmp(data.data(), kMagic, 8) != 0)
    throw Error(ErrorKind::kFormat, src + ": expected a robustcap recording (magic RCAPREC1)");
  const std::uint32_t header_size = load_le<std::uint32_t>(data.data() + 8);
  if (12 + static_cast<std::size_t>(header_size) > data.size())
    throw Error(ErrorKind::kFormat, src + ": header of " + std::to_string(header_size) + " bytes, file has " +
                                        std::to_string(data.size() - 12));
  const nlohmann::json h = nlohmann::json::parse(data.begin() + 12, data.begin() + 12 + header_size, nullptr, false);
  if (h.is_discarded() || !h.is_object() || h.value("format", "") != "robustcap-recording")
    throw Error(ErrorKind::kFormat, src + ": header: expected a robustcap-recording JSON object");
  if (header_field<int>(h, "version", 0, src) != 1) throw Error(ErrorKind::kUnsupported, src + ": header version: expected 1");
  Recording r;
  r.header.weights = header_field<std::string>(h, "weights", "", src);
  r.header.live_estimator = header_field<std::string>(h, "estimator", "live", src) == "live";
  r.header.max_subjects = header_field<int>(h, "max_subjects", 4, src);
  if (r.header.max_subjects < 1 || r.header.max_subjects > 64)
    throw Error(ErrorKind::kFormat, src + ": header max_subjects: expected 1..64, got " + std::to_string(r.header.max_subjects));
  r.header.name = header_field<std::string>(h, "name", "", src);
  r.header.started_utc = header_field<std::string>(h, "started_utc", "", src);
  if (h.contains("calibration") && !h["calibration"].is_null())
    r.header.calibration = calibration_from_json(h["calibration"], src + ": header calibration");
  std::size_t pos = 12 + header_size;
  while (pos < data.size()) {
    if (pos + 4 > data.size()) {
      r.truncated_tail = true;
      break;
    }
    const std::uint32_t n = load_le<std::uint32_t>(data.data() + pos);
    if (n == 0)
      throw Error(ErrorKind::kFormat, src + ": record " + std::to_string(r.records.size()) + " at byte " +
                                          std::to_string(pos) + ": length 0, expected >= 1");
    if (pos + 4 + n > data.size()) {
      r.truncated_tail = true;
      break;
    }
    const std::uint8_t kind = data[pos + 4];
    if (kind != 1 && kind != 2)
      throw Error(ErrorKind::kFormat, src + ": record " + std::to_string(r.records.size()) + " at byte " +
                                          std::to_string(pos) + ": kind " + std::to_string(kind) + ", expected 1 or 2");
    if (kind == 2 && n - 1 != kPoseFrameBytes)
      throw Error(ErrorKind::kFormat, src + ": record " + std::to_string(r.records.size()) + ": output of " +
                                          std::to_string(n - 1) + " bytes, expected " + std::to_string(kPoseFrameBytes));
    r.records.push_back({static_cast<RecordKind>(kind), std::vector<std::uint8_t>(data.begin() + pos + 5, data.begin() + pos + 4 + n)});
    pos += 4 + n;
  }
  return r;
}

ReplayReport replay(const Recording& recording, const fusion::MethodWeights& weights, const body::BodyModel& body,
                    const std::function<void(const PoseFrame&, const LiveEngine&)>& on_pose) {
  EngineOptions options;
  options.max_subjects = recording.header.max_subjects;
  options.estimator = recording.header.live_estimator ? fusion::EstimatorOptions::live_values() : fusion::EstimatorOptions{};
  LiveEngine engine(weights, body, recording.header.calibration, options);
  std::vector<const std::vector<std::uint8_t>*> recorded;
  for (const auto& rec : recording.records)
    if (rec.kind == RecordKind::kOutput) recorded.push_back(&rec.payload);
  ReplayReport report;
  report.recorded_outputs = recorded.size();
  Packet packet;
  PoseFrame pose;
  std::array<std::uint8_t, kPoseFrameBytes> bytes;
  for (const auto& rec : recording.records) {
    if (rec.kind != RecordKind::kInput) continue;
    ++report.inputs;
    if (!parse_packet(rec.payload, packet)) continue;
    HandleResult result;
    if (!engine.handle(packet, pose, result) || result != HandleResult::kPose) continue;
    const std::uint64_t index = report.replayed_outputs++;
    serialize_pose_frame(pose, bytes);
    if (index >= recorded.size() || std::memcmp(bytes.data(), recorded[index]->data(), kPoseFrameBytes) != 0) {
      // Outputs past the recorded ones are a difference only when the file is whole (a killed
      // server may have lost its last output record).
      if (index < recorded.size() || !recording.truncated_tail) {
        ++report.mismatches;
        if (report.first_mismatch < 0) report.first_mismatch = static_cast<std::int64_t>(index);
      }
    }
    if (on_pose) on_pose(pose, engine);
  }
  return report;
}

}  // namespace robustcap::live
