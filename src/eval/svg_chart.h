#pragma once
// Private: the two chart kinds the report draws, as standalone SVG documents.
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "robustcap/eval/report.h"

namespace robustcap::eval {

struct LineSeries {
  std::string name;
  std::string color;
  std::vector<double> values;  // one per frame, starting at first_frame
  int first_frame = 0;
};

struct LineChart {
  std::string title;
  std::string y_label;
  double fps = 60;  // x axis in seconds
  std::vector<LineSeries> series;
  std::vector<EpisodeMark> episodes;                   // shaded bands
  std::vector<std::pair<double, std::string>> thresholds;  // dashed horizontal lines
  double y_max = 0;                                    // <= 0: from the data
};

struct BarSeries {
  std::string name;
  std::string color;
  std::vector<double> values;  // one per label
};

struct BarChart {
  std::string title;
  std::string y_label;
  std::vector<std::string> labels;
  std::vector<BarSeries> series;
};

std::string svg_line_chart(const LineChart& chart);
std::string svg_bar_chart(const BarChart& chart);
// Fill colour of an episode kind ("occlude", "dark", "out", "lost").
std::string episode_color(std::string_view kind);

}  // namespace robustcap::eval
