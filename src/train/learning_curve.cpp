// CSV logs and hand-written SVG learning curves.
#include "learning_curve.h"


#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "robustcap/base/escape_xml.h"
#include "robustcap/base/error.h"

namespace robustcap::train {
namespace {

std::ofstream open_for_write(const std::filesystem::path& path) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(ErrorKind::kIo, path.string() + ": cannot open for writing");
  return out;
}

std::string fmt(double v, const char* spec = "%.6g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, spec, v);
  return buf;
}


// Log10 range of the positive finite values, padded so a flat curve still has height.
std::pair<double, double> log_range(const std::vector<double>& values) {
  double lo = INFINITY, hi = -INFINITY;
  for (double v : values) {
    if (v > 0 && std::isfinite(v)) {
      lo = std::min(lo, std::log10(v));
      hi = std::max(hi, std::log10(v));
    }
  }
  if (!std::isfinite(lo)) return {-1, 0};
  lo = std::floor(lo * 4) / 4;
  hi = std::ceil(hi * 4) / 4;
  if (hi - lo < 0.25) hi = lo + 0.25;
  return {lo, hi};
}

}  // namespace

void write_epoch_csv(const std::filesystem::path& path, const std::vector<EpochRow>& rows) {
  auto out = open_for_write(path);
  out << "epoch,train_loss,validation_loss,validation_metric,learning_rate,elapsed_s\n";
  for (const auto& r : rows) {
    out << r.epoch << ',' << fmt(r.train_loss, "%.9g") << ',' << fmt(r.validation_loss, "%.9g") << ','
        << fmt(r.validation_metric, "%.9g") << ',' << fmt(r.learning_rate, "%.9g") << ','
        << fmt(r.elapsed_s, "%.3f") << '\n';
  }
  if (!out) throw Error(ErrorKind::kIo, path.string() + ": write failed");
}

void write_learning_curve_svg(const std::filesystem::path& path, const std::string& title,
                              const std::string& metric_name, const std::vector<EpochRow>& rows) {
  constexpr double kWidth = 720, kHeight = 420, kLeft = 80, kRight = 80, kTop = 50, kBottom = 60;
  const double plot_w = kWidth - kLeft - kRight, plot_h = kHeight - kTop - kBottom;
  std::vector<double> train, metric;
  for (const auto& r : rows) {
    train.push_back(r.train_loss);
    metric.push_back(r.validation_metric);
  }
  const auto [train_lo, train_hi] = log_range(train);
  const auto [metric_lo, metric_hi] = log_range(metric);
  const int last_epoch = rows.empty() ? 1 : std::max(1, rows.back().epoch);
  auto x_of = [&](int epoch) { return kLeft + plot_w * (last_epoch == 1 ? 0.5 : (epoch - 1.0) / (last_epoch - 1.0)); };
  auto y_of = [&](double v, double lo, double hi) {
    const double l = v > 0 && std::isfinite(v) ? std::log10(v) : lo;
    return kTop + plot_h * (1.0 - (l - lo) / (hi - lo));
  };
  std::ostringstream svg;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kWidth << "\" height=\"" << kHeight
      << "\" viewBox=\"0 0 " << kWidth << ' ' << kHeight << "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg << "<text x=\"" << kWidth / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"16\">" << escape_xml(title)
      << "</text>\n";
  svg << "<rect x=\"" << kLeft << "\" y=\"" << kTop << "\" width=\"" << plot_w << "\" height=\"" << plot_h
      << "\" fill=\"none\" stroke=\"black\"/>\n";
  // Decade and quarter-decade ticks on both log axes.
  auto axis_ticks = [&](double lo, double hi, bool left, const char* colour) {
    for (double l = lo; l <= hi + 1e-9; l += 0.25) {
      const double y = kTop + plot_h * (1.0 - (l - lo) / (hi - lo));
      const double x0 = left ? kLeft - 5 : kLeft + plot_w, x1 = left ? kLeft : kLeft + plot_w + 5;
      svg << "<line x1=\"" << x0 << "\" y1=\"" << y << "\" x2=\"" << x1 << "\" y2=\"" << y << "\" stroke=\"black\"/>\n";
      if (left) svg << "<line x1=\"" << kLeft << "\" y1=\"" << y << "\" x2=\"" << kLeft + plot_w << "\" y2=\"" << y
                    << "\" stroke=\"#eeeeee\"/>\n";
      svg << "<text x=\"" << (left ? kLeft - 8 : kLeft + plot_w + 8) << "\" y=\"" << y + 4 << "\" text-anchor=\""
          << (left ? "end" : "start") << "\" fill=\"" << colour << "\">" << fmt(std::pow(10.0, l), "%.3g") << "</text>\n";
    }
  };
  axis_ticks(train_lo, train_hi, true, "#1f77b4");
  axis_ticks(metric_lo, metric_hi, false, "#d62728");
  const int step = std::max(1, last_epoch / 10);
  for (int e = 1; e <= last_epoch; e += step) {
    const double x = x_of(e);
    svg << "<line x1=\"" << x << "\" y1=\"" << kTop + plot_h << "\" x2=\"" << x << "\" y2=\"" << kTop + plot_h + 5
        << "\" stroke=\"black\"/>\n<text x=\"" << x << "\" y=\"" << kTop + plot_h + 18
        << "\" text-anchor=\"middle\">" << e << "</text>\n";
  }
  svg << "<text x=\"" << kLeft + plot_w / 2 << "\" y=\"" << kHeight - 15 << "\" text-anchor=\"middle\">epoch</text>\n";
  auto polyline = [&](const std::vector<double>& v, double lo, double hi, const char* colour) {
    svg << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"2\" points=\"";
    for (std::size_t i = 0; i < rows.size(); ++i) svg << fmt(x_of(rows[i].epoch), "%.2f") << ',' << fmt(y_of(v[i], lo, hi), "%.2f") << ' ';
    svg << "\"/>\n";
  };
  polyline(train, train_lo, train_hi, "#1f77b4");
  polyline(metric, metric_lo, metric_hi, "#d62728");
  svg << "<text x=\"" << kLeft + 10 << "\" y=\"" << kTop + 16 << "\" fill=\"#1f77b4\">training loss (left, log)</text>\n";
  svg << "<text x=\"" << kLeft + 10 << "\" y=\"" << kTop + 32 << "\" fill=\"#d62728\">validation "
      << escape_xml(metric_name) << " (right, log)</text>\n";
  svg << "</svg>\n";
  auto out = open_for_write(path);
  out << svg.str();
  if (!out) throw Error(ErrorKind::kIo, path.string() + ": write failed");
}

}  // namespace robustcap::train
