// Text table, JSON, episode marks and posed joints for the evaluation report.
#include <cmath>
#include <cstdio>
#include <fstream>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/eval/report.h"
#include "robustcap/math/filled.h"

namespace robustcap::eval {
namespace {

bool parse_int(std::string_view text, int& value) {
  if (text.empty() || text.size() > 9) return false;
  int v = 0;
  for (char c : text) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + (c - '0');
  }
  value = v;
  return true;
}

std::string fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

nlohmann::json to_array(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(std::round(x * 1e6) / 1e6);  // micro-units keep the file small
  return a;
}

}  // namespace

EpisodeMark parse_episode_mark(std::string_view text, std::string_view source) {
  auto fail = [&]() -> EpisodeMark {
    throw Error(ErrorKind::kFormat, std::string(source) + " is '" + std::string(text) +
                                        "', expected KIND[:PART]:FIRST-END with END > FIRST");
  };
  const auto first_colon = text.find(':');
  const auto last_colon = text.rfind(':');
  if (first_colon == std::string_view::npos || first_colon == 0) return fail();
  const std::string_view range = text.substr(last_colon + 1);
  const auto dash = range.find('-');
  if (dash == std::string_view::npos) return fail();
  EpisodeMark mark;
  if (!parse_int(range.substr(0, dash), mark.first_frame) || !parse_int(range.substr(dash + 1), mark.end_frame) ||
      mark.end_frame <= mark.first_frame) {
    return fail();
  }
  mark.label = std::string(text);
  mark.kind = std::string(text.substr(0, first_colon));
  return mark;
}

std::vector<Vec3f> posed_joints(const body::BodyModel& body, const MotionView& motion) {
  std::vector<Vec3f> out(static_cast<std::size_t>(motion.frames) * body::kNumJoints);
  std::array<Mat3f, body::kNumJoints> global = math::identity_matrices<body::kNumJoints>();
  for (int t = 0; t < motion.frames; ++t) {
    const auto tu = static_cast<std::size_t>(t);
    const Vec3f root = motion.tran.empty() ? Vec3f::Zero() : motion.tran[tu];
    body::forward_kinematics(body, motion.pose.subspan(tu * body::kNumJoints, body::kNumJoints), root, global,
                             std::span<Vec3f>(out).subspan(tu * body::kNumJoints, body::kNumJoints));
  }
  return out;
}

void ReportOptions::validate() const {
  if (max_view_frames < 2) {
    throw Error(ErrorKind::kValue, "report options: max_view_frames is " + std::to_string(max_view_frames) +
                                       ", expected >= 2");
  }
}

std::string format_metrics_table(std::span<const SequenceReport> sequences, const SequenceMetrics* mean) {
  if (sequences.empty()) return {};
  const SequenceMetrics& first = sequences.front().metrics;
  std::string out;
  out += "keypoints for MPJPE/PA-MPJPE: ";
  out += first.keypoint_set == KeypointSet::kH36m14
             ? "14 H36M keypoints (first 14 regressor rows, pelvis-centred)\n"
             : "24 SMPL joints (no regressor given), root at the origin\n";
  std::size_t name_width = 8;
  for (const auto& s : sequences) name_width = std::max(name_width, s.name.size());
  if (mean) name_width = std::max<std::size_t>(name_width, 4);
  char line[512];
  std::snprintf(line, sizeof line, "%-*s %6s %8s %8s %8s %8s %8s %8s %10s %9s %9s %9s\n",
                static_cast<int>(name_width), "sequence", "frames", "MPJPE", "PA-MPJPE", "PVE", "SIP", "AngErr",
                "JPE", "Jitter", "TranErr", "TranErr", "TranErr");
  out += line;
  std::snprintf(line, sizeof line, "%-*s %6s %8s %8s %8s %8s %8s %8s %10s %9s %9s %9s\n",
                static_cast<int>(name_width), "", "", "mm", "mm", "mm", "deg", "deg", "cm", "km/s^3", "cm none",
                "cm first", "cm last");
  out += line;
  auto row = [&](const std::string& name, const SequenceMetrics& m) {
    const std::string pve = m.has_mesh ? fixed(m.pve_m * 1000, 1) : "-";
    std::array<std::string, 3> tran;
    for (std::size_t a = 0; a < tran.size(); ++a) {
      tran[a] = m.has_translation ? fixed(m.translation_error_m[a] * 100, 2) : "-";
    }
    std::snprintf(line, sizeof line, "%-*s %6d %8.1f %8.1f %8s %8.2f %8.2f %8.2f %10.3f %9s %9s %9s\n",
                  static_cast<int>(name_width), name.c_str(), m.frames, m.mpjpe_m * 1000, m.pa_mpjpe_m * 1000,
                  pve.c_str(), m.sip_error_deg, m.angular_error_deg, m.joint_position_error_cm, m.jitter_km_s3,
                  tran[0].c_str(), tran[1].c_str(), tran[2].c_str());
    out += line;
  };
  for (const auto& s : sequences) row(s.name, s.metrics);
  if (mean) row("mean", *mean);
  return out;
}

nlohmann::json metrics_to_json(const SequenceMetrics& m, bool include_per_frame) {
  nlohmann::json j;
  j["keypoints"] = std::string(to_string(m.keypoint_set));
  j["frames"] = m.frames;
  j["mpjpe_m"] = m.mpjpe_m;
  j["pa_mpjpe_m"] = m.pa_mpjpe_m;
  j["pve_m"] = m.has_mesh ? nlohmann::json(m.pve_m) : nlohmann::json(nullptr);
  j["sip_error_deg"] = m.sip_error_deg;
  j["angular_error_deg"] = m.angular_error_deg;
  j["joint_position_error_cm"] = m.joint_position_error_cm;
  j["jitter_km_s3"] = m.jitter_km_s3;
  j["truth_jitter_km_s3"] = m.truth_jitter_km_s3;
  nlohmann::json tran = nlohmann::json::object();
  for (std::size_t a = 0; a < kTranslationAlignments.size(); ++a) {
    tran[std::string(to_string(kTranslationAlignments[a]))] =
        m.has_translation ? nlohmann::json(m.translation_error_m[a]) : nlohmann::json(nullptr);
  }
  j["translation_error_m"] = tran;
  nlohmann::json per_joint;
  per_joint["angular_error_deg"] = std::vector<double>(m.angular_error_per_joint_deg.begin(), m.angular_error_per_joint_deg.end());
  per_joint["position_error_cm"] = std::vector<double>(m.position_error_per_joint_cm.begin(), m.position_error_per_joint_cm.end());
  per_joint["mpjpe_per_keypoint_m"] = m.mpjpe_per_keypoint_m;
  j["per_joint"] = per_joint;
  if (include_per_frame) {
    nlohmann::json pf;
    pf["mpjpe_m"] = to_array(m.mpjpe_per_frame_m);
    pf["pa_mpjpe_m"] = to_array(m.pa_mpjpe_per_frame_m);
    if (m.has_mesh) pf["pve_m"] = to_array(m.pve_per_frame_m);
    pf["sip_error_deg"] = to_array(m.sip_error_per_frame_deg);
    pf["angular_error_deg"] = to_array(m.angular_error_per_frame_deg);
    pf["joint_position_error_cm"] = to_array(m.joint_position_error_per_frame_cm);
    pf["jitter_km_s3"] = to_array(m.jitter_per_frame_km_s3);
    if (m.has_translation) {
      for (std::size_t a = 0; a < kTranslationAlignments.size(); ++a) {
        pf["translation_error_m"][std::string(to_string(kTranslationAlignments[a]))] =
            to_array(m.translation_error_per_frame_m[a]);
      }
    }
    j["per_frame"] = pf;
  }
  return j;
}

nlohmann::json report_to_json(std::span<const SequenceReport> sequences, const SequenceMetrics* mean) {
  nlohmann::json j;
  j["units"] = "metres (_m), centimetres (_cm), degrees (_deg), km/s^3 (_km_s3)";
  j["sequences"] = nlohmann::json::array();
  for (const auto& s : sequences) {
    nlohmann::json e = metrics_to_json(s.metrics, true);
    e["name"] = s.name;
    e["fps"] = s.fps;
    nlohmann::json episodes = nlohmann::json::array();
    for (const auto& ep : s.episodes) episodes.push_back({{"label", ep.label}, {"first_frame", ep.first_frame}, {"end_frame", ep.end_frame}});
    e["episodes"] = episodes;
    j["sequences"].push_back(e);
  }
  if (mean) j["mean"] = metrics_to_json(*mean, false);
  return j;
}

void write_text_file(const std::filesystem::path& path, std::string_view text) {
  std::ofstream f(path, std::ios::binary);
  if (!f) throw Error(ErrorKind::kIo, path.string() + ": cannot open for writing");
  f.write(text.data(), static_cast<std::streamsize>(text.size()));
  if (!f) throw Error(ErrorKind::kIo, path.string() + ": write failed");
}

}  // namespace robustcap::eval
