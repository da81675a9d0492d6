#pragma once
// The authors' evaluation protocol on their preprocessed test sets (spec §9.1-9.2, their
// evaluate.py), the online pass and, when asked, the offline refinement of spec §8 after it: what
// each dataset does differently (first frame, flat floor, gravity, translation error, exclusions) and
// the run over a test set.
//
// The test files are read by eval/test_set.h: the authors' own files as their preprocess.py writes
// them, or robustcap's flattened layout; docs/evaluation.md describes both and the reasons for every
// rule below. Per (sequence, view): reset the estimator, gravity R_CW (0,-1,0) (per frame for 3DPW),
// the dataset's first-frame rule, flat floor off for 3DPW, then the metrics of eval/metrics.h.
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/eval/metrics.h"
#include "robustcap/eval/report.h"
#include "robustcap/nn/precision.h"
#include "robustcap/nn/recurrent_net.h"
#include "robustcap/refine/pose_prior.h"
#include "robustcap/refine/refinement.h"

namespace robustcap::eval {

enum class Dataset : std::uint8_t { kTotalCapture, kAist, k3dpw, k3dpwOcc };
std::string_view to_string(Dataset dataset) noexcept;  // "totalcapture", "aist", "3dpw", "3dpw-occ"
// Throws robustcap::Error(kUsage) for another name.
Dataset parse_dataset_name(std::string_view name);

// How the first frame of every (sequence, view) reaches the estimator (spec §5.3).
enum class FirstFrameRule : std::uint8_t {
  // first_frame = true and no known root: the visual branch runs whatever the confidence and the root
  // comes from rnn6 (evaluate_tc_ours).
  kFirstFrame,
  // first_tran = the true root of frame 0, first_frame left false (evaluate_aist_ours,
  // evaluate_pw3d_ours): the root is known, the networks see frame 0 like any other frame.
  kFirstTran,
};
std::string_view to_string(FirstFrameRule rule) noexcept;  // "first_frame", "first_tran"

// What the protocol does differently per dataset (the table of docs/evaluation.md).
struct DatasetProtocol {
  FirstFrameRule first_frame_rule = FirstFrameRule::kFirstTran;
  bool use_flat_floor = true;        // false for 3DPW (`net.use_flat_floor = False`)
  bool gravity_per_frame = false;    // 3DPW: the camera moves, g = R_CW(t) (0,-1,0) on every frame
  bool evaluate_translation = true;  // false for 3DPW (moving camera)
  // The translation error the authors print: AIST++ as is, TotalCapture after aligning the last frame.
  TranslationAlignment translation_alignment = TranslationAlignment::kNone;
  // The authors' `joint2d_mp` holds MediaPipe's normalised (x, y) (times 1920 x 1080 to pixels):
  // AIST++ and TotalCapture; 3DPW's holds pixels.
  bool normalised_keypoints = true;
};
DatasetProtocol protocol_of(Dataset dataset) noexcept;

// Image size the MediaPipe-normalised keypoints are scaled by (spec §9.1; both datasets' videos).
inline constexpr float kNormalisedImageWidth = 1920.0f;
inline constexpr float kNormalisedImageHeight = 1080.0f;

// TotalCapture: the 45 sorted sequences of the authors' preprocessing, of which 2, 12 and 42 are
// dropped ("video-motion not aligned", spec §6.5). Their preprocess.py drops them before saving, so
// their test.pt holds 42 entries and the entry at position p is not sequence p.
inline constexpr int kTotalCaptureSequences = 45;
inline constexpr std::array<int, 3> kTotalCaptureExcludedSequences = {2, 12, 42};
bool is_totalcapture_excluded(int sequence_index) noexcept;
// The sequence index of the entry at `position` in a TotalCapture file of `count` sequences that
// carries no index of its own: with all 45, the position; with the 42 their preprocess.py keeps, the
// position-th index that is not excluded. nullopt for any other count (the index cannot be known).
std::optional<int> totalcapture_sequence_index(int position, int count) noexcept;

// The test file of DIR: test.pt, except for 3dpw-occ, whose preprocess.py writes test_occ.pt (used
// when present, else test.pt).
std::filesystem::path test_set_path(const std::filesystem::path& data_dir, Dataset dataset);

struct DatasetOptions {
  Dataset dataset = Dataset::kAist;  // which protocol (first frame, floor, gravity, exclusions)
  int max_entries = 0;               // evaluate at most this many (sequence, view) entries (0 = all)
  // The online pass runs the entries in lockstep batches (fusion::run_sequences): worker threads
  // (0: one per hardware thread) and entries per batch. The figures do not depend on either.
  int threads = 0;
  int batch = nn::kMaxStepBatch;
  // The networks' weights at this precision (fusion::MethodWeights::with_precision; fp32 is the
  // authors' arithmetic); unset: the precision the file was saved in.
  std::optional<nn::Precision> precision;
  // The offline refinement after the online pass (the authors' `run_smplify=True`), with the view's
  // K: each SequenceReport then carries refined_metrics and refined_joints. `prior` must outlive the run.
  const refine::PosePrior* prior = nullptr;
  std::optional<refine::RefineOptions> refine;
  // Throws robustcap::Error(kValue) when max_entries < 0, threads < 0, batch < 1, or refine is set
  // without a prior.
  void validate() const;
};

struct DatasetRun {
  std::vector<SequenceReport> sequences;  // evaluated (sequence, view) entries, in file order
  std::vector<std::string> notes;         // protocol notes for the table and report
  int excluded = 0;                       // entries skipped by the exclusion rules
};

// Runs the online estimator over every kept (sequence, view) of the data set in `data_dir`
// (test_set_path) and evaluates it with `model`. Throws robustcap::Error naming the file and entry.
DatasetRun run_dataset_protocol(const std::filesystem::path& data_dir, const std::filesystem::path& weights,
                                const MetricsModel& model, const DatasetOptions& options);

}  // namespace robustcap::eval
