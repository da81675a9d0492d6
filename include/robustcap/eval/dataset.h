#pragma once
// The authors' evaluation protocol on their preprocessed test sets (spec §9.1-9.2), online pass only
// (the offline SMPLify refinement of spec §8 is out of scope).
//
// The test file `DIR/test.pt` (torch.save) is a dict of lists, one entry per (sequence, view), read
// with io::read_torch_file; its layout is documented in docs/evaluation.md (which names are
// assumptions). Per entry: reset the estimator, gravity R_CW (0,-1,0) (per frame for 3DPW), the
// dataset's first-frame handling, flat floor off for 3DPW, the dataset's exclusions.
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/eval/metrics.h"
#include "robustcap/eval/report.h"

namespace robustcap::eval {

enum class Dataset : std::uint8_t { kTotalCapture, kAist, k3dpw, k3dpwOcc };
std::string_view to_string(Dataset dataset) noexcept;  // "totalcapture", "aist", "3dpw", "3dpw-occ"
// Throws robustcap::Error(kUsage) for another name.
Dataset parse_dataset_name(std::string_view name);

// TotalCapture sequences dropped by the authors ("video-motion not aligned", spec §6.5).
inline constexpr std::array<int, 3> kTotalCaptureExcludedSequences = {2, 12, 42};
// Image size the MediaPipe-normalised keypoints (`joint2d_mp`) are scaled by (spec §9.1).
inline constexpr float kNormalisedImageWidth = 1920.0f;
inline constexpr float kNormalisedImageHeight = 1080.0f;

// One (sequence, view) of a test set, converted to the estimator's inputs and the truth.
struct TestEntry {
  std::string name;
  int sequence_index = 0;  // TotalCapture exclusions are by sequence index
  int frames = 0;
  std::vector<Mat3f> pose;      // frames x 24 true local rotations, joint 0 in the camera frame
  std::vector<Vec3f> tran;      // frames true root positions, camera frame
  std::vector<Vec3f> acc;       // frames x 6, camera frame, m/s^2
  std::vector<Mat3f> ori;       // frames x 6, camera_R_bone
  std::vector<float> kp2d;      // frames x 33 x 3: (x, y) on the z = 1 plane (K^-1 applied), confidence
  std::vector<Vec3f> gravity;   // 1 (per sequence) or frames (per frame) unit gravity, camera frame
  bool excluded = false;        // by the dataset's exclusion list
};

// Reads `test.pt` of the layout in docs/evaluation.md. `not_aligned` lists AIST++ entry names to
// exclude. Throws robustcap::Error naming the file, key and entry ("test.pt: pose[3] is [10,24],
// expected [T,24,3] or [T,24,3,3]").
std::vector<TestEntry> read_test_set(const std::filesystem::path& test_pt, Dataset dataset,
                                     const std::vector<std::string>& not_aligned = {});

struct DatasetOptions {
  Dataset dataset = Dataset::kAist;  // which protocol (first frame, floor, gravity, exclusions)
  int max_entries = 0;               // evaluate at most this many entries (0 = all), for quick checks
  // Throws robustcap::Error(kValue) when max_entries < 0.
  void validate() const;
};

struct DatasetRun {
  std::vector<SequenceReport> sequences;  // evaluated entries, in file order
  std::vector<std::string> notes;         // protocol notes for the table and report
  int excluded = 0;                       // entries skipped by the exclusion lists
};

// Runs the online estimator over every kept entry of DIR/test.pt and evaluates it with `model`.
DatasetRun run_dataset_protocol(const std::filesystem::path& data_dir, const std::filesystem::path& weights,
                                const MetricsModel& model, const DatasetOptions& options);

}  // namespace robustcap::eval
