#pragma once
// Evaluation reports: the text table, the JSON document, SVG plots and one self-contained HTML
// report (summary table, error over time, per-joint errors, confidence and contact over time with
// the vision-failure episodes marked, and an animated three.js view of prediction against truth).
//
// The HTML file carries everything it needs (three.js is embedded into the library at build time,
// plots are inline SVG), so it opens offline from a file:// URL.
#include <array>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/eval/metrics.h"

namespace robustcap::eval {

// A stretch of frames [first_frame, end_frame) where vision was made to fail (the sensor file's
// `episodes`, e.g. "occlude:left_arm:120-200").
struct EpisodeMark {
  std::string label;  // the episode text as stored
  std::string kind;   // "occlude", "dark", "out", "lost", ...
  int first_frame = 0;
  int end_frame = 0;
};
// Parses "KIND[:PART]:FIRST-END". Throws robustcap::Error(kFormat) naming `source`:
// "truth.npz: episodes[2] is 'dark:9', expected KIND[:PART]:FIRST-END".
EpisodeMark parse_episode_mark(std::string_view text, std::string_view source);

// Everything the report shows about one sequence.
struct SequenceReport {
  std::string name;
  SequenceMetrics metrics;
  double fps = 60.0;
  std::vector<float> confidence;             // [T] per-frame visual confidence, or empty
  std::vector<std::array<float, 2>> contact;  // [T] (left, right) foot contact probability, or empty
  std::vector<EpisodeMark> episodes;
  // Posed joints for the 3D view, camera frame, metres: frames x 24 (with the root translation when
  // known, else root at the origin).
  std::vector<Vec3f> predicted_joints;
  std::vector<Vec3f> true_joints;
  // The offline refinement of the same sequence (spec §8), when it ran: its metrics against the same
  // truth and its posed joints (like predicted_joints). The report shows it beside the online result.
  std::optional<SequenceMetrics> refined_metrics;
  std::vector<Vec3f> refined_joints;
};

// Joint positions of a motion in the camera frame (FK with the root translation; root at the origin
// when tran is empty), frames x 24.
std::vector<Vec3f> posed_joints(const body::BodyModel& body, const MotionView& motion);

struct ReportOptions {
  std::string title = "robustcap evaluation";  // page title and heading
  // Free-text lines shown under the heading (what was evaluated, protocol notes).
  std::vector<std::string> notes;
  // At most this many frames per sequence go into the 3D view (evenly subsampled beyond), to keep
  // the file small.
  int max_view_frames = 3600;
  // Throws robustcap::Error(kValue) when max_view_frames < 2.
  void validate() const;
};

// The table printed by `robustcap eval`: one row per sequence plus the mean when there are several.
std::string format_metrics_table(std::span<const SequenceReport> sequences, const SequenceMetrics* mean);

// JSON: {"keypoints": ..., "sequences": [{name, frames, metrics..., per_frame..., per_joint...}],
// "mean": {...}} with units in the key names.
nlohmann::json metrics_to_json(const SequenceMetrics& metrics, bool include_per_frame);
nlohmann::json report_to_json(std::span<const SequenceReport> sequences, const SequenceMetrics* mean);

// One named SVG plot ("seq01_error_over_time.svg", "<svg ...>...</svg>").
struct SvgPlot {
  std::string file_name;
  std::string title;
  std::string svg;
};
// The plots of one sequence: error over time, translation error over time (when evaluated),
// per-joint errors, confidence and contact with the episodes (when present).
std::vector<SvgPlot> sequence_plots(const SequenceReport& sequence);
// The per-sequence bar chart of a batch (MPJPE and PA-MPJPE per sequence); empty for one sequence.
std::vector<SvgPlot> summary_plots(std::span<const SequenceReport> sequences);

// Whether this build embeds three.js (web/node_modules existed when CMake ran).
bool report_has_three_js() noexcept;
// The complete HTML page. Throws robustcap::Error(kUnsupported) when the build has no three.js.
std::string render_html_report(std::span<const SequenceReport> sequences, const SequenceMetrics* mean,
                               const ReportOptions& options = {});

// Writes text to a file; throws robustcap::Error(kIo) naming it.
void write_text_file(const std::filesystem::path& path, std::string_view text);

}  // namespace robustcap::eval
