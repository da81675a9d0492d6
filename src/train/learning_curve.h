#pragma once
// Per-epoch training history of one network and its CSV log and SVG learning curve (no libtorch).
#include <filesystem>
#include <string>
#include <vector>

namespace robustcap::train {

struct EpochRow {
  int epoch = 0;
  double train_loss = 0;
  double validation_loss = 0;
  double validation_metric = 0;
  double learning_rate = 0;
  double elapsed_s = 0;
};

// "epoch,train_loss,validation_loss,validation_metric,learning_rate,elapsed_s" and one row per epoch.
void write_epoch_csv(const std::filesystem::path& path, const std::vector<EpochRow>& rows);
// A self-contained SVG: training loss and validation metric against epoch on a log10 axis each
// (their own scales, left and right), axes with ticks, a legend and the title.
void write_learning_curve_svg(const std::filesystem::path& path, const std::string& title,
                              const std::string& metric_name, const std::vector<EpochRow>& rows);

}  // namespace robustcap::train
