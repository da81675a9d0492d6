// robustcap camera calibrate: K from rendered chessboard photos, written to camera.json; bad input is
// one line naming the file and exit code 2.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "camera/chessboard_render.h"
#include "cli/cli_runner.h"
#include "robustcap/io/camera_intrinsics.h"

namespace robustcap::testing {
namespace {

namespace fs = std::filesystem;

int lines(const std::string& text) {
  int n = 0;
  for (char c : text) n += c == '\n' ? 1 : 0;
  return n;
}

TEST(CameraCli, CalibrateWritesTheRenderingCamerasK) {
  TestDir dir("camera_cli");
  io::ChessboardSpec board;
  board.inner_cols = 7;
  board.inner_rows = 5;
  board.square_m = 0.03;
  Eigen::Matrix3d K;
  K << 700.0, 0.0, 322.0, 0.0, 700.0, 238.0, 0.0, 0.0, 1.0;
  std::mt19937 rng(11);
  const double d = 3.14159265358979 / 180.0;
  const double views[][5] = {{0, 0, 0.6, 0, 0},     {-0.06, -0.04, 0.65, 25, -20}, {0.06, 0.04, 0.65, -25, 20},
                             {0.05, -0.04, 0.7, 20, 25}, {-0.05, 0.04, 0.7, -20, -25}, {0, 0, 0.55, 35, 10},
                             {0, 0.03, 0.6, -35, 0},       {0, -0.03, 0.62, 0, 35}};
  std::string files;
  int i = 0;
  for (const auto& v : views) {
    const auto pose = board_pose(board, Eigen::Vector3d(v[0], v[1], v[2]), v[3] * d, v[4] * d, 0.1 * i);
    const fs::path path = dir / ("board" + std::to_string(i++) + ".png");
    ASSERT_TRUE(cv::imwrite(path.string(),
                            render_chessboard(K, 640, 480, pose.camera_R_board, pose.p_camera_board, board, 2.0, rng)));
    files += " \"" + path.string() + "\"";
  }
  const fs::path out = dir / "camera.json";
  const auto result =
      run_cli_split("camera calibrate" + files + " --board 7x5 --square-mm 30 -v -o \"" + out.string() + "\"", dir);
  ASSERT_EQ(result.exit_code, 0) << result.out << result.err;
  EXPECT_TRUE(contains(result.out, "the 7x5 board found in 8 of 8 views, 8 used; 640 x 480 px")) << result.out;
  EXPECT_TRUE(contains(result.out, "reprojection error")) << result.out;
  const io::CameraIntrinsics c = io::read_camera_intrinsics(out);
  EXPECT_NEAR(c.K(0, 0), 700.0, 7.0);
  EXPECT_NEAR(c.K(1, 1), 700.0, 7.0);
  EXPECT_NEAR(c.K(0, 2), 322.0, 4.0);
  EXPECT_NEAR(c.K(1, 2), 238.0, 4.0);
  EXPECT_EQ(c.board.inner_cols, 7);
  EXPECT_DOUBLE_EQ(c.board.square_m, 0.03);
}

TEST(CameraCli, BadInputIsOneLineAndExitCode2) {
  TestDir dir("camera_cli");
  const fs::path text = dir / "photo.jpg";
  std::ofstream(text) << "not a photo";
  const fs::path out = dir / "camera.json";
  auto result = run_cli_split("camera calibrate \"" + text.string() + "\" -o \"" + out.string() + "\"", dir);
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_EQ(lines(result.err), 1) << result.err;
  EXPECT_TRUE(contains(result.err, text.string() + ": cannot be read as an image")) << result.err;
  EXPECT_FALSE(fs::exists(out));

  result = run_cli_split("camera calibrate \"" + text.string() + "\" --board 9by6 -o \"" + out.string() + "\"", dir);
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_TRUE(contains(result.err, "--board: expected COLSxROWS inner corners (e.g. 9x6), got '9by6'")) << result.err;

  result = run_cli_split("camera calibrate \"" + text.string() + "\" --square-mm 0 -o \"" + out.string() + "\"", dir);
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_TRUE(contains(result.err, "expected a positive square size")) << result.err;
}

}  // namespace
}  // namespace robustcap::testing
