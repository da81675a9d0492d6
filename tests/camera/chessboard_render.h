#pragma once
// Synthetic chessboard views for the calibration tests: a board of (inner_cols + 1) x (inner_rows + 1)
// squares with a one-square white margin, seen by an ideal pinhole camera K (no distortion), rendered
// by casting a ray through each sub-pixel (supersample x supersample per pixel, averaged) and
// intersecting it with the board's plane, then 8-bit grey with Gaussian noise. The board frame: x
// along a row of inner corners, y down the columns, origin at the first inner corner, z = 0 on the
// board; camera frame: OpenCV's (x right, y down, z forward).
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/core.hpp>

#include "robustcap/io/camera_intrinsics.h"

namespace robustcap::testing {

inline cv::Mat render_chessboard(const Eigen::Matrix3d& K, int width, int height, const Eigen::Matrix3d& camera_R_board,
                                 const Eigen::Vector3d& p_camera_board, const io::ChessboardSpec& board,
                                 double noise_sigma, std::mt19937& rng, int supersample = 2) {
  cv::Mat image(height, width, CV_8UC1);
  const Eigen::Matrix3d K_inv = K.inverse();
  const Eigen::Vector3d normal = camera_R_board.col(2);
  const double plane = normal.dot(p_camera_board);
  const double s = board.square_m;
  std::normal_distribution<double> noise(0.0, noise_sigma);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      double sum = 0.0;
      for (int a = 0; a < supersample; ++a) {
        for (int b = 0; b < supersample; ++b) {
          // Pixel centres at integer coordinates (OpenCV's convention).
          const Eigen::Vector3d ray =
              K_inv * Eigen::Vector3d(u - 0.5 + (b + 0.5) / supersample, v - 0.5 + (a + 0.5) / supersample, 1.0);
          double value = 100.0;  // background
          const double denom = normal.dot(ray);
          if (std::abs(denom) > 1e-12 && plane / denom > 0) {
            const Eigen::Vector3d p_board = camera_R_board.transpose() * (ray * (plane / denom) - p_camera_board);
            const double i = std::floor(p_board.x() / s), j = std::floor(p_board.y() / s);
            const bool on_board = i >= -2 && i <= board.inner_cols && j >= -2 && j <= board.inner_rows;
            const bool on_squares = i >= -1 && i <= board.inner_cols - 1 && j >= -1 && j <= board.inner_rows - 1;
            if (on_board) value = on_squares && (static_cast<long>(i + j) & 1) == 0 ? 20.0 : 235.0;
          }
          sum += value;
        }
      }
      const double grey = sum / (supersample * supersample) + noise(rng);
      image.at<unsigned char>(v, u) = static_cast<unsigned char>(std::lround(std::clamp(grey, 0.0, 255.0)));
    }
  }
  return image;
}

// The board's pose for a view: its centre at p_camera_centre, tilted by `tilt_x_rad` and `tilt_y_rad`
// about the camera's x and y axes and turned by `roll_rad` about its normal.
struct BoardPose {
  Eigen::Matrix3d camera_R_board;
  Eigen::Vector3d p_camera_board;
};
inline BoardPose board_pose(const io::ChessboardSpec& board, const Eigen::Vector3d& p_camera_centre, double tilt_x_rad,
                            double tilt_y_rad, double roll_rad) {
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(tilt_x_rad, Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(tilt_y_rad, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  const Eigen::Vector3d centre_board((board.inner_cols - 1) * board.square_m / 2,
                                     (board.inner_rows - 1) * board.square_m / 2, 0.0);
  return {R, p_camera_centre - R * centre_board};
}

}  // namespace robustcap::testing
