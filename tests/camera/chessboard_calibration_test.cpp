// camera::calibrate_chessboard on rendered views of a known camera: K recovered, bad inputs named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "camera/chessboard_render.h"
#include "cli/cli_runner.h"
#include "robustcap/base/error.h"
#include "robustcap/camera/chessboard_calibration.h"

namespace robustcap::camera {
namespace {

namespace fs = std::filesystem;
using robustcap::testing::TestDir;

constexpr int kWidth = 960, kHeight = 540;

Eigen::Matrix3d true_K() {
  Eigen::Matrix3d K;
  K << 760.0, 0.0, 478.5, 0.0, 752.0, 266.0, 0.0, 0.0, 1.0;  // fx != fy and an off-centre principal point
  return K;
}

// Ten views that fill different parts of the image at different tilts (what a user is told to do).
std::vector<cv::Mat> board_views(const io::ChessboardSpec& board, std::uint32_t seed) {
  struct View {
    double x, y, z, tilt_x_deg, tilt_y_deg, roll_deg;
  };
  const std::vector<View> views = {
      {0.00, 0.00, 0.80, 0, 0, 0},      {-0.15, -0.08, 0.85, 20, -25, 5}, {0.15, -0.08, 0.85, -20, 25, -8},
      {-0.15, 0.08, 0.90, -25, -20, 10}, {0.15, 0.08, 0.90, 25, 20, -5},   {0.00, 0.00, 0.70, 35, 0, 15},
      {0.00, 0.00, 0.75, 0, 35, -15},   {-0.05, 0.05, 1.00, -30, 10, 0},  {0.08, -0.04, 0.65, 10, -30, 20},
      {0.00, 0.02, 1.10, 15, 15, -20}};
  std::mt19937 rng(seed);
  std::vector<cv::Mat> images;
  constexpr double kDeg = 3.14159265358979 / 180.0;
  for (const View& v : views) {
    const auto pose = testing::board_pose(board, Eigen::Vector3d(v.x, v.y, v.z), v.tilt_x_deg * kDeg,
                                          v.tilt_y_deg * kDeg, v.roll_deg * kDeg);
    images.push_back(testing::render_chessboard(true_K(), kWidth, kHeight, pose.camera_R_board, pose.p_camera_board,
                                                board, 2.0, rng));
  }
  return images;
}

std::vector<fs::path> write_images(const std::vector<cv::Mat>& images, const fs::path& dir, const std::string& ext) {
  std::vector<fs::path> paths;
  for (std::size_t i = 0; i < images.size(); ++i) {
    paths.push_back(dir / ("view" + std::to_string(i) + ext));
    EXPECT_TRUE(cv::imwrite(paths.back().string(), images[i]));
  }
  return paths;
}

void expect_true_K(const io::CameraIntrinsics& k, double rel_focal, double px_centre) {
  const Eigen::Matrix3d K = true_K();
  EXPECT_NEAR(k.K(0, 0), K(0, 0), rel_focal * K(0, 0));
  EXPECT_NEAR(k.K(1, 1), K(1, 1), rel_focal * K(1, 1));
  EXPECT_NEAR(k.K(0, 2), K(0, 2), px_centre);
  EXPECT_NEAR(k.K(1, 2), K(1, 2), px_centre);
  EXPECT_EQ(k.width_px, kWidth);
  EXPECT_EQ(k.height_px, kHeight);
}

TEST(ChessboardCalibration, RecoversTheRenderingCameraFromImages) {
  TestDir dir("camera_calibration");
  const io::ChessboardSpec board;  // spec §10.7's 9 x 6, 38.6 mm
  const auto paths = write_images(board_views(board, 1), dir, ".png");
  int calls = 0;
  const ChessboardCalibration result = calibrate_chessboard(paths, {}, [&](int done, int total) {
    ++calls;
    EXPECT_EQ(done, calls);
    EXPECT_EQ(total, 10);
  });
  EXPECT_EQ(calls, 10);
  expect_true_K(result.intrinsics, 0.005, 3.0);
  EXPECT_LT(result.intrinsics.reprojection_rms_px, 0.3);
  EXPECT_EQ(result.intrinsics.views, 10);
  EXPECT_LT(std::abs(result.intrinsics.distortion[0]), 0.05);  // rendered without distortion
  ASSERT_EQ(result.views.size(), 10u);
  for (const auto& v : result.views) {
    EXPECT_TRUE(v.found && v.used) << v.source;
    EXPECT_LT(v.rms_px, 0.5) << v.source;
  }
}

TEST(ChessboardCalibration, SkipsViewsWithoutTheBoardAndHonoursMaxViews) {
  TestDir dir("camera_calibration");
  const io::ChessboardSpec board;
  auto paths = write_images(board_views(board, 2), dir, ".png");
  cv::Mat empty(kHeight, kWidth, CV_8UC3, cv::Scalar(90, 100, 110));  // a colour frame with no board
  paths.insert(paths.begin() + 3, dir / "empty.jpg");
  ASSERT_TRUE(cv::imwrite(paths[3].string(), empty));
  ChessboardCalibrationOptions options;
  options.max_views = 6;
  const ChessboardCalibration result = calibrate_chessboard(paths, options);
  ASSERT_EQ(result.views.size(), 11u);
  EXPECT_FALSE(result.views[3].found);
  EXPECT_FALSE(result.views[3].used);
  int used = 0;
  for (const auto& v : result.views) used += v.used ? 1 : 0;
  EXPECT_EQ(used, 6);
  EXPECT_EQ(result.intrinsics.views, 6);
  expect_true_K(result.intrinsics, 0.01, 5.0);
}

TEST(ChessboardCalibration, ReadsViewsFromAVideo) {
  TestDir dir("camera_calibration");
  const io::ChessboardSpec board;
  const fs::path video = dir / "board.avi";
  {
    cv::VideoWriter writer(video.string(), cv::CAP_OPENCV_MJPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0,
                           cv::Size(kWidth, kHeight), true);
    ASSERT_TRUE(writer.isOpened());
    for (const cv::Mat& grey : board_views(board, 3)) {
      cv::Mat bgr;
      cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
      for (int repeat = 0; repeat < 2; ++repeat) writer.write(bgr);  // each view twice: the stride skips one
    }
  }
  ChessboardCalibrationOptions options;
  options.video_stride = 2;
  const std::vector<fs::path> inputs = {video};
  const ChessboardCalibration result = calibrate_chessboard(inputs, options);
  ASSERT_EQ(result.views.size(), 10u);
  EXPECT_EQ(result.views[1].source, video.string() + "#frame 2");
  EXPECT_EQ(result.intrinsics.views, 10);
  expect_true_K(result.intrinsics, 0.01, 4.0);  // JPEG-compressed frames
}

TEST(ChessboardCalibration, TooFewViewsNamesTheCounts) {
  TestDir dir("camera_calibration");
  io::ChessboardSpec board;
  auto views = board_views(board, 4);
  views.resize(2);
  const auto paths = write_images(views, dir, ".png");
  try {
    (void)calibrate_chessboard(paths);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kMissing);
    EXPECT_NE(std::string(e.what()).find("found them in 2 of 2"), std::string::npos) << e.what();
  }
}

TEST(ChessboardCalibration, BadFilesAreNamed) {
  TestDir dir("camera_calibration");
  const fs::path text = dir / "notes.png";
  {
    std::ofstream(text) << "not an image";
  }
  const std::vector<fs::path> inputs = {text};
  try {
    (void)calibrate_chessboard(inputs);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
    EXPECT_NE(std::string(e.what()).find(text.string() + ": cannot be read as an image"), std::string::npos) << e.what();
  }
  const std::vector<fs::path> missing = {dir / "absent.png"};
  EXPECT_THROW((void)calibrate_chessboard(missing), Error);
  const fs::path fake_video = dir / "clip.mp4";
  {
    std::ofstream(fake_video) << "not a video";
  }
  const std::vector<fs::path> videos = {fake_video};
  try {
    (void)calibrate_chessboard(videos);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
    EXPECT_NE(std::string(e.what()).find("clip.mp4: cannot be read as a video"), std::string::npos) << e.what();
  }
  // Views of different sizes.
  const io::ChessboardSpec board;
  auto paths = write_images(board_views(board, 6), dir, ".png");
  cv::Mat small;
  cv::resize(cv::imread(paths[0].string()), small, cv::Size(kWidth / 2, kHeight / 2));
  const fs::path small_path = dir / "small.png";
  ASSERT_TRUE(cv::imwrite(small_path.string(), small));
  paths.push_back(small_path);
  try {
    (void)calibrate_chessboard(paths);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(std::string(e.what()).find("small.png: expected every view at 960 x 540"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace robustcap::camera
