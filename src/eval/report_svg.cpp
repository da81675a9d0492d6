// Inline SVG plots for the evaluation report (no plotting library: a few lines of geometry).
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "robustcap/base/escape_xml.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/eval/report.h"

#include "svg_chart.h"

namespace robustcap::eval {
namespace {

constexpr int kWidth = 880;
constexpr int kHeight = 260;
constexpr int kLeft = 64, kRight = 175, kTop = 34, kBottom = 42;

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", v);
  return b;
}


// A "nice" axis step (1, 2 or 5 times a power of ten) giving about `ticks` intervals.
double nice_step(double range, int ticks) {
  if (!(range > 0)) return 1;
  const double raw = range / ticks;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (raw <= m * p) return m * p;
  }
  return 10 * p;
}

std::string tick_label(double v, double step) {
  char b[32];
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step)));
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  return b;
}

std::string svg_open(const std::string& title) {
  return "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 " + std::to_string(kWidth) + " " +
         std::to_string(kHeight) + "\" width=\"" + std::to_string(kWidth) + "\" height=\"" + std::to_string(kHeight) +
         "\" font-family=\"Helvetica, Arial, sans-serif\" font-size=\"12\" role=\"img\" aria-label=\"" +
         escape_xml(title) + "\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n<text x=\"" +
         std::to_string(kLeft) + "\" y=\"20\" font-size=\"14\" font-weight=\"bold\" fill=\"#1f2933\">" +
         escape_xml(title) + "</text>\n";
}

// Axes, grid and y ticks for a plot area mapping [x0, x1] x [0, y_max].
std::string axes(double x0, double x1, double y_max, const std::string& x_label, const std::string& y_label,
                 bool x_numeric) {
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom;
  std::string s;
  const double ys = nice_step(y_max, 4);
  for (double v = 0; v <= y_max * 1.0001; v += ys) {
    const double y = kTop + ph - v / y_max * ph;
    s += "<line x1=\"" + num(kLeft) + "\" y1=\"" + num(y) + "\" x2=\"" + num(kLeft + pw) + "\" y2=\"" + num(y) +
         "\" stroke=\"#e4e7eb\"/>\n";
    s += "<text x=\"" + num(kLeft - 6) + "\" y=\"" + num(y + 4) + "\" text-anchor=\"end\" fill=\"#52606d\">" +
         tick_label(v, ys) + "</text>\n";
  }
  if (x_numeric) {
    const double xs = nice_step(x1 - x0, 8);
    for (double v = std::ceil(x0 / xs) * xs; v <= x1 * 1.0001; v += xs) {
      const double x = kLeft + (v - x0) / (x1 - x0) * pw;
      s += "<line x1=\"" + num(x) + "\" y1=\"" + num(kTop + ph) + "\" x2=\"" + num(x) + "\" y2=\"" + num(kTop + ph + 4) +
           "\" stroke=\"#52606d\"/>\n";
      s += "<text x=\"" + num(x) + "\" y=\"" + num(kTop + ph + 17) + "\" text-anchor=\"middle\" fill=\"#52606d\">" +
           tick_label(v, xs) + "</text>\n";
    }
  }
  s += "<line x1=\"" + num(kLeft) + "\" y1=\"" + num(kTop + ph) + "\" x2=\"" + num(kLeft + pw) + "\" y2=\"" +
       num(kTop + ph) + "\" stroke=\"#52606d\"/>\n";
  s += "<line x1=\"" + num(kLeft) + "\" y1=\"" + num(kTop) + "\" x2=\"" + num(kLeft) + "\" y2=\"" + num(kTop + ph) +
       "\" stroke=\"#52606d\"/>\n";
  s += "<text x=\"" + num(kLeft + pw / 2) + "\" y=\"" + num(kHeight - 6) + "\" text-anchor=\"middle\" fill=\"#3e4c59\">" +
       escape_xml(x_label) + "</text>\n";
  s += "<text transform=\"translate(16," + num(kTop + ph / 2) + ") rotate(-90)\" text-anchor=\"middle\" fill=\"#3e4c59\">" +
       escape_xml(y_label) + "</text>\n";
  return s;
}

std::string legend(const std::vector<std::pair<std::string, std::string>>& items, bool boxes) {
  std::string s;
  double y = kTop + 8;
  const double x = kWidth - kRight + 14;
  for (const auto& [name, color] : items) {
    if (boxes) {
      s += "<rect x=\"" + num(x) + "\" y=\"" + num(y - 8) + "\" width=\"14\" height=\"10\" fill=\"" + color +
           "\" opacity=\"0.5\"/>\n";
    } else {
      s += "<line x1=\"" + num(x) + "\" y1=\"" + num(y - 3) + "\" x2=\"" + num(x + 16) + "\" y2=\"" + num(y - 3) +
           "\" stroke=\"" + color + "\" stroke-width=\"2.5\"/>\n";
    }
    s += "<text x=\"" + num(x + 22) + "\" y=\"" + num(y + 1) + "\" fill=\"#3e4c59\">" + escape_xml(name) + "</text>\n";
    y += 18;
  }
  return s;
}

}  // namespace

std::string episode_color(std::string_view kind) {
  if (kind == "occlude") return "#f0b429";
  if (kind == "dark") return "#7b8794";
  if (kind == "out") return "#9446ed";
  if (kind == "lost") return "#e12d39";
  return "#cbd2d9";
}

std::string svg_line_chart(const LineChart& chart) {
  std::size_t frames = 0;
  double y_max = chart.y_max;
  for (const auto& s : chart.series) {
    frames = std::max(frames, s.values.size() + static_cast<std::size_t>(s.first_frame));
    if (chart.y_max <= 0) {
      for (double v : s.values) {
        if (std::isfinite(v)) y_max = std::max(y_max, v);
      }
    }
  }
  if (!(y_max > 0)) y_max = 1;
  if (chart.y_max <= 0) y_max *= 1.08;
  const double fps = chart.fps > 0 ? chart.fps : 60;
  const double duration_s = std::max(1.0, static_cast<double>(frames)) / fps;
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom;
  auto px = [&](double frame) { return kLeft + frame / fps / duration_s * pw; };
  auto py = [&](double v) { return kTop + ph - std::clamp(v, 0.0, y_max) / y_max * ph; };

  std::string s = svg_open(chart.title);
  std::vector<std::pair<std::string, std::string>> episode_legend;
  for (const auto& e : chart.episodes) {
    const double x0 = px(e.first_frame), x1 = px(std::min<double>(e.end_frame, static_cast<double>(frames)));
    const std::string color = episode_color(e.kind);
    s += "<rect x=\"" + num(x0) + "\" y=\"" + num(kTop) + "\" width=\"" + num(std::max(1.0, x1 - x0)) +
         "\" height=\"" + num(ph) + "\" fill=\"" + color + "\" opacity=\"0.22\"><title>" + escape_xml(e.label) +
         "</title></rect>\n";
    bool seen = false;
    for (const auto& [name, c] : episode_legend) seen = seen || name == e.kind;
    if (!seen) episode_legend.emplace_back(e.kind, color);
  }
  s += axes(0, duration_s, y_max, "time (s)", chart.y_label, true);
  for (const auto& [y, label] : chart.thresholds) {
    s += "<line x1=\"" + num(kLeft) + "\" y1=\"" + num(py(y)) + "\" x2=\"" + num(kLeft + pw) + "\" y2=\"" + num(py(y)) +
         "\" stroke=\"#9aa5b1\" stroke-dasharray=\"5,4\"/>\n<text x=\"" + num(kLeft + pw - 4) + "\" y=\"" +
         num(py(y) - 4) + "\" text-anchor=\"end\" fill=\"#7b8794\" font-size=\"10\">" + escape_xml(label) + "</text>\n";
  }
  std::vector<std::pair<std::string, std::string>> items;
  for (const auto& series : chart.series) {
    if (series.values.empty()) continue;
    // At most ~2 points per pixel: long sequences would otherwise make huge files.
    const std::size_t step = std::max<std::size_t>(1, series.values.size() / static_cast<std::size_t>(pw * 2));
    std::string points;
    for (std::size_t i = 0; i < series.values.size(); i += step) {
      points += num(px(static_cast<double>(i) + series.first_frame)) + "," + num(py(series.values[i])) + " ";
    }
    s += "<polyline fill=\"none\" stroke=\"" + series.color + "\" stroke-width=\"1.6\" stroke-linejoin=\"round\" points=\"" +
         points + "\"/>\n";
    items.emplace_back(series.name, series.color);
  }
  s += legend(items, false);
  if (!episode_legend.empty()) {
    std::string l = legend(episode_legend, true);
    // Episode boxes go below the line legend.
    const double shift = 18.0 * static_cast<double>(items.size()) + 8;
    s += "<g transform=\"translate(0," + num(shift) + ")\">\n" + l + "</g>\n";
  }
  s += "</svg>\n";
  return s;
}

std::string svg_bar_chart(const BarChart& chart) {
  const std::size_t n = chart.labels.size();
  double y_max = 0;
  for (const auto& series : chart.series) {
    for (double v : series.values) y_max = std::max(y_max, v);
  }
  if (!(y_max > 0)) y_max = 1;
  y_max *= 1.1;
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom - 30;
  std::string s = svg_open(chart.title);
  s += "<g>\n";
  // Axes reuse the line-chart geometry with a taller bottom margin for rotated labels.
  const double ys = nice_step(y_max, 4);
  for (double v = 0; v <= y_max * 1.0001; v += ys) {
    const double y = kTop + ph - v / y_max * ph;
    s += "<line x1=\"" + num(kLeft) + "\" y1=\"" + num(y) + "\" x2=\"" + num(kLeft + pw) + "\" y2=\"" + num(y) +
         "\" stroke=\"#e4e7eb\"/>\n<text x=\"" + num(kLeft - 6) + "\" y=\"" + num(y + 4) +
         "\" text-anchor=\"end\" fill=\"#52606d\">" + tick_label(v, ys) + "</text>\n";
  }
  s += "<text transform=\"translate(16," + num(kTop + ph / 2) + ") rotate(-90)\" text-anchor=\"middle\" fill=\"#3e4c59\">" +
       escape_xml(chart.y_label) + "</text>\n";
  const double slot = n ? pw / static_cast<double>(n) : pw;
  const double bar = slot * 0.8 / std::max<std::size_t>(1, chart.series.size());
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < chart.series.size(); ++k) {
      const double v = i < chart.series[k].values.size() ? chart.series[k].values[i] : 0;
      const double h = v / y_max * ph;
      const double x = kLeft + slot * static_cast<double>(i) + slot * 0.1 + bar * static_cast<double>(k);
      s += "<rect x=\"" + num(x) + "\" y=\"" + num(kTop + ph - h) + "\" width=\"" + num(std::max(1.0, bar - 1)) +
           "\" height=\"" + num(h) + "\" fill=\"" + chart.series[k].color + "\"><title>" + escape_xml(chart.labels[i]) +
           " " + escape_xml(chart.series[k].name) + ": " + num(v) + "</title></rect>\n";
    }
    const double cx = kLeft + slot * (static_cast<double>(i) + 0.5);
    s += "<text transform=\"translate(" + num(cx + 3) + "," + num(kTop + ph + 8) +
         ") rotate(45)\" font-size=\"10\" fill=\"#3e4c59\">" + escape_xml(chart.labels[i]) + "</text>\n";
  }
  s += "<line x1=\"" + num(kLeft) + "\" y1=\"" + num(kTop + ph) + "\" x2=\"" + num(kLeft + pw) + "\" y2=\"" +
       num(kTop + ph) + "\" stroke=\"#52606d\"/>\n</g>\n";
  std::vector<std::pair<std::string, std::string>> items;
  for (const auto& series : chart.series) items.emplace_back(series.name, series.color);
  s += legend(items, true);
  s += "</svg>\n";
  return s;
}

std::vector<SvgPlot> sequence_plots(const SequenceReport& seq) {
  const SequenceMetrics& m = seq.metrics;
  std::vector<SvgPlot> plots;
  const std::string kp = m.keypoint_set == KeypointSet::kH36m14 ? "14 H36M keypoints" : "24 joints";
  auto scaled = [](const std::vector<double>& v, double k) {
    std::vector<double> out(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) out[i] = v[i] * k;
    return out;
  };

  LineChart error{"Joint error over time (" + kp + ")", "error (mm)", seq.fps, {}, seq.episodes, {}, 0};
  error.series.push_back({"MPJPE", "#d64545", scaled(m.mpjpe_per_frame_m, 1000), 0});
  error.series.push_back({"PA-MPJPE", "#2680c2", scaled(m.pa_mpjpe_per_frame_m, 1000), 0});
  if (seq.refined_metrics) error.series.push_back({"MPJPE refined", "#3f9142", scaled(seq.refined_metrics->mpjpe_per_frame_m, 1000), 0});
  if (m.has_mesh) error.series.push_back({"PVE", "#3f9142", scaled(m.pve_per_frame_m, 1000), 0});
  plots.push_back({seq.name + "_error_over_time.svg", error.title, svg_line_chart(error)});

  LineChart angle{"Global angular error over time", "error (deg)", seq.fps, {}, seq.episodes, {}, 0};
  angle.series.push_back({"SIP (hips, shoulders)", "#9446ed", m.sip_error_per_frame_deg, 0});
  angle.series.push_back({"all 24 joints", "#e67e22", m.angular_error_per_frame_deg, 0});
  plots.push_back({seq.name + "_angular_error_over_time.svg", angle.title, svg_line_chart(angle)});

  if (m.has_translation) {
    LineChart tran{"Root translation error over time", "error (cm)", seq.fps, {}, seq.episodes, {}, 0};
    const std::array<const char*, 3> colors = {"#d64545", "#2680c2", "#3f9142"};
    for (std::size_t a = 0; a < kTranslationAlignments.size(); ++a) {
      tran.series.push_back({"aligned: " + std::string(to_string(kTranslationAlignments[a])), colors[a],
                             scaled(m.translation_error_per_frame_m[a], 100), 0});
    }
    plots.push_back({seq.name + "_translation_error_over_time.svg", tran.title, svg_line_chart(tran)});
  }

  BarChart joints{"Per-joint error (mean over frames)", "", {}, {}};
  for (int j = 0; j < body::kNumJoints; ++j) joints.labels.emplace_back(body::joint_name(j));
  joints.series.push_back({"angular error (deg)", "#e67e22",
                           std::vector<double>(m.angular_error_per_joint_deg.begin(), m.angular_error_per_joint_deg.end())});
  joints.series.push_back({"position error (cm)", "#2680c2",
                           std::vector<double>(m.position_error_per_joint_cm.begin(), m.position_error_per_joint_cm.end())});
  joints.y_label = "deg / cm";
  plots.push_back({seq.name + "_per_joint_error.svg", joints.title, svg_bar_chart(joints)});

  if (!seq.confidence.empty() || !seq.contact.empty()) {
    LineChart conf{"Visual confidence and foot contact", "probability", seq.fps, {}, seq.episodes, {}, 1.0};
    if (!seq.confidence.empty()) {
      conf.series.push_back({"confidence", "#1f2933", std::vector<double>(seq.confidence.begin(), seq.confidence.end()), 0});
      conf.thresholds = {{0.7, "conf_lo 0.7"}, {0.8, "conf_hi 0.8"}};
    }
    if (!seq.contact.empty()) {
      std::vector<double> left, right;
      for (const auto& c : seq.contact) {
        left.push_back(c[0]);
        right.push_back(c[1]);
      }
      conf.series.push_back({"contact left", "#2680c2", std::move(left), 0});
      conf.series.push_back({"contact right", "#3f9142", std::move(right), 0});
    }
    plots.push_back({seq.name + "_confidence_contact.svg", conf.title, svg_line_chart(conf)});
  }
  return plots;
}

std::vector<SvgPlot> summary_plots(std::span<const SequenceReport> sequences) {
  if (sequences.size() < 2) return {};
  BarChart chart{"Per-sequence error", "error (mm)", {}, {}};
  std::vector<double> mpjpe, pa;
  for (const auto& s : sequences) {
    chart.labels.push_back(s.name);
    mpjpe.push_back(s.metrics.mpjpe_m * 1000);
    pa.push_back(s.metrics.pa_mpjpe_m * 1000);
  }
  chart.series.push_back({"MPJPE", "#d64545", std::move(mpjpe)});
  chart.series.push_back({"PA-MPJPE", "#2680c2", std::move(pa)});
  return {{"summary_per_sequence.svg", chart.title, svg_bar_chart(chart)}};
}

}  // namespace robustcap::eval
