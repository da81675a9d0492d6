#pragma once
// Session recordings: every accepted input packet and every output pose, in arrival order, in an
// append-only file written with one write(2) per record, so a killed server loses at most the record
// it was writing. `robustcap replay` feeds the inputs through a fresh LiveEngine and compares its
// poses with the recorded ones byte for byte.
//
// Layout (little-endian): "RCAPREC1", u32 header length, the header JSON ({"format":
// "robustcap-recording", "version": 1, "weights": name, "estimator": "live"|"paper",
// "max_subjects": n, "calibration": {...}|null, "name": take name, "started_utc": ISO 8601}); then records: u32 n (bytes after this field),
// u8 kind (1 = input packet, 2 = output pose), n - 1 payload bytes (the packet as received, or a
// serialized PoseFrame, engine.h).
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/live/engine.h"

namespace robustcap::live {

enum class RecordKind : std::uint8_t { kInput = 1, kOutput = 2 };

// The header fields that rebuild the engine.
struct RecordingHeader {
  std::string weights;          // the weights' file name (replay checks it matches)
  bool live_estimator = true;   // EstimatorOptions::live_values() or the paper's defaults
  int max_subjects = 4;
  std::optional<Calibration> calibration;
  std::string name;             // the take's name (serve --record-dir); empty for serve --record
  std::string started_utc;      // when the recording started, ISO 8601 UTC ("2026-12-16T21:09:44Z")
};
nlohmann::json recording_header_json(const RecordingHeader& header);

class RecordingWriter {
 public:
  // Creates (truncates) the file and writes the header. Throws robustcap::Error(kIo).
  RecordingWriter(const std::filesystem::path& path, const RecordingHeader& header, std::size_t max_payload_bytes);
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;
  // One record each; never allocate or throw (a failed write is counted).
  void write_input(std::span<const std::uint8_t> packet) noexcept;
  void write_output(const PoseFrame& frame) noexcept;
  std::uint64_t write_errors() const noexcept { return write_errors_; }

 private:
  void write_record(RecordKind kind, std::span<const std::uint8_t> payload) noexcept;
  int fd_ = -1;
  std::vector<std::uint8_t> buffer_;
  std::uint64_t write_errors_ = 0;
};

struct Recording {
  RecordingHeader header;
  struct Record {
    RecordKind kind;
    std::vector<std::uint8_t> payload;
  };
  std::vector<Record> records;
  bool truncated_tail = false;  // the last record was cut short (the writer was killed mid-write)
};
// Throws robustcap::Error naming the file and the offset ("rec.bin: record 12 at byte 4410: kind 7,
// expected 1 or 2").
Recording read_recording(const std::filesystem::path& path);
// The same from bytes in memory; `source` names them in messages.
Recording parse_recording(std::span<const std::uint8_t> data, std::string_view source);

struct ReplayReport {
  std::uint64_t inputs = 0;
  std::uint64_t recorded_outputs = 0;
  std::uint64_t replayed_outputs = 0;
  std::uint64_t mismatches = 0;       // replayed poses whose bytes differ from the recorded ones
  std::int64_t first_mismatch = -1;   // output index of the first difference, -1 if none
  bool bit_exact() const noexcept { return mismatches == 0 && recorded_outputs == replayed_outputs; }
};
// Feeds the recording's inputs through a fresh engine; `on_pose` (optional) sees each replayed pose
// with the engine that produced it (LiveEngine::sensor_frame says what the step ran on).
ReplayReport replay(const Recording& recording, const fusion::MethodWeights& weights, const body::BodyModel& body,
                    const std::function<void(const PoseFrame&, const LiveEngine&)>& on_pose = {});

}  // namespace robustcap::live
