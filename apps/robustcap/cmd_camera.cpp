// robustcap camera calibrate: a camera's intrinsics K from chessboard views (spec §10.7).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "command_registry.h"
#include "progress_bar.h"
#include "robustcap/base/error.h"
#include "robustcap/camera/chessboard_calibration.h"
#include "robustcap/io/camera_intrinsics.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

struct CameraCalibrateArgs {
  std::vector<std::string> inputs;
  std::string output;
  std::string board = "9x6";
  double square_mm = 38.6;
  camera::ChessboardCalibrationOptions options;
  bool verbose = false;
  bool quiet = false;
};

// "9x6" -> 9, 6.
void parse_board(const std::string& text, io::ChessboardSpec& board) {
  const auto x = text.find_first_of("xX");
  try {
    std::size_t used_cols = 0, used_rows = 0;
    if (x == std::string::npos) throw std::invalid_argument(text);
    board.inner_cols = std::stoi(text.substr(0, x), &used_cols);
    board.inner_rows = std::stoi(text.substr(x + 1), &used_rows);
    if (used_cols != x || used_rows != text.size() - x - 1) throw std::invalid_argument(text);
  } catch (const std::logic_error&) {
    throw Error(ErrorKind::kUsage, "--board: expected COLSxROWS inner corners (e.g. 9x6), got '" + text + "'");
  }
}

int run_calibrate(CameraCalibrateArgs& args) {
  parse_board(args.board, args.options.board);
  args.options.board.square_m = args.square_mm / 1000.0;
  args.options.validate();
  std::vector<fs::path> inputs(args.inputs.begin(), args.inputs.end());
  ProgressBar bar("views", !args.quiet);
  const camera::ChessboardCalibration result =
      camera::calibrate_chessboard(inputs, args.options, [&](int done, int total) { bar.update(done, total); });
  const io::CameraIntrinsics& k = result.intrinsics;
  io::write_camera_intrinsics(args.output, k);
  if (args.quiet) return 0;
  int found = 0;
  for (const auto& v : result.views) found += v.found ? 1 : 0;
  if (args.verbose) {
    std::printf("%-60s %-6s %-5s %s\n", "view", "board", "used", "rms px");
    for (const auto& v : result.views) {
      std::printf("%-60s %-6s %-5s %s\n", v.source.c_str(), v.found ? "found" : "-", v.used ? "yes" : "-",
                  v.used ? std::to_string(v.rms_px).substr(0, 5).c_str() : "");
    }
  }
  std::printf("camera: the %dx%d board found in %d of %zu views, %d used; %d x %d px\n", k.board.inner_cols,
              k.board.inner_rows, found, result.views.size(), k.views, k.width_px, k.height_px);
  std::printf("camera: fx %.2f  fy %.2f  cx %.2f  cy %.2f px (horizontal field of view %.1f deg)\n", k.K(0, 0),
              k.K(1, 1), k.K(0, 2), k.K(1, 2), 2.0 * std::atan(k.width_px / (2.0 * k.K(0, 0))) * 180.0 / 3.14159265358979);
  std::printf("camera: distortion k1 %.4f k2 %.4f p1 %.4f p2 %.4f k3 %.4f (the method ignores it, spec 10.7)\n",
              k.distortion[0], k.distortion[1], k.distortion[2], k.distortion[3], k.distortion[4]);
  std::printf("camera: reprojection error %.3f px RMS -> %s\n", k.reprojection_rms_px, args.output.c_str());
  if (k.reprojection_rms_px > 1.0) {
    std::fprintf(stderr,
                 "camera: warning: an RMS above 1 px usually means a board that moved or blurred, a bent board, or a "
                 "wrong --square-mm; --verbose lists each view's error\n");
  }
  return 0;
}

const CommandRegistration registration("camera", 58, [](CLI::App& app) -> RunFunction {
  app.description("Camera intrinsics for the live capture and the sensor files (spec 10.7).");
  app.require_subcommand(1);
  CLI::App* calibrate = app.add_subcommand(
      "calibrate",
      "Measure a camera's intrinsics K from views of a printed chessboard: photos (PNG, JPEG, ...) or videos\n"
      "(MP4, AVI, MOV, MKV, WEBM), mixed as you like. Hold the board still in each view, fill different parts of\n"
      "the image, tilt it up to about 45 degrees; 15-30 views are plenty. Writes camera.json (K, the image size,\n"
      "OpenCV's distortion, the reprojection error; io/camera_intrinsics.h reads it). Exit code 2 on unreadable\n"
      "files or too few views showing the whole board.");
  auto args = std::make_shared<CameraCalibrateArgs>();
  calibrate->add_option("INPUT", args->inputs, "images and videos of the chessboard")->required();
  calibrate->add_option("-o,--output", args->output, "camera file to write (.json)")->required();
  calibrate->add_option("--board", args->board, "inner corners of the board, COLSxROWS (spec 10.7: 9x6)")
      ->capture_default_str();
  calibrate->add_option("--square-mm", args->square_mm, "edge of one printed square, millimetres (measure it)")
      ->capture_default_str();
  calibrate->add_option("--max-views", args->options.max_views, "views used at most, spread over those found")
      ->capture_default_str();
  calibrate->add_option("--min-views", args->options.min_views, "fewer views with the whole board is an error (>= 3)")
      ->capture_default_str();
  calibrate->add_option("--video-stride", args->options.video_stride, "try every N-th frame of a video")
      ->capture_default_str();
  calibrate->add_flag("-v,--verbose", args->verbose, "list every view: board found, used, its reprojection error");
  calibrate->add_flag("-q,--quiet", args->quiet, "no progress or summary");
  return [args] { return run_calibrate(*args); };
});

}  // namespace
}  // namespace robustcap::cli
