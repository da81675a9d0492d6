#pragma once
// A camera's intrinsics file (`camera.json`): what `robustcap camera calibrate` writes and what reads
// it back (the capture page's K, `run --K`-style tools). The pinhole matrix K in pixels for the
// image size it was measured at, OpenCV's distortion coefficients (the method itself ignores
// distortion, spec §10.7) and how well the calibration fitted.
//
//   {"format": "robustcap-camera", "version": 1, "image_size": [1280, 720],
//    "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "distortion": [k1, k2, p1, p2, k3],
//    "reprojection_rms_px": 0.21, "views": 28,
//    "board": {"inner_corners": [9, 6], "square_m": 0.0386}}
#include <array>
#include <filesystem>
#include <string>
#include <string_view>

#include <Eigen/Core>

namespace robustcap::io {

struct ChessboardSpec {
  int inner_cols = 9;        // inner corners along the board's long side (spec §10.7: 9 x 6)
  int inner_rows = 6;
  double square_m = 0.0386;  // edge of one square, metres
  // Throws robustcap::Error(kValue) for fewer than 2 x 2 inner corners or a square that is not
  // positive and finite.
  void validate() const;
};

struct CameraIntrinsics {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // [fx 0 cx; 0 fy cy; 0 0 1], pixels
  int width_px = 0;                                 // the image size K belongs to
  int height_px = 0;
  std::array<double, 5> distortion{};  // OpenCV's k1, k2, p1, p2, k3
  double reprojection_rms_px = 0.0;    // RMS distance of the detected to the reprojected corners
  int views = 0;                       // board views the calibration used
  ChessboardSpec board;                // the board it was measured with

  // K for the same camera delivering another image size (a capture scaled from the calibrated
  // one): K scaled by width / width_px in x and height / height_px in y. Throws Error(kValue) for
  // a size that is not positive.
  Eigen::Matrix3d K_for(int width, int height) const;
  // Throws Error(kValue) naming what is wrong: a non-positive size or focal length, a principal
  // point off the image, a K whose last row is not (0, 0, 1), a non-finite entry.
  void validate() const;
};

// Write / read the file above. Errors name the file: Error(kIo) when it cannot be opened or written,
// Error(kFormat) for what is not such a file (not JSON, another "format", a missing or mistyped
// key), Error(kValue) for values validate() refuses.
void write_camera_intrinsics(const std::filesystem::path& path, const CameraIntrinsics& intrinsics);
CameraIntrinsics read_camera_intrinsics(const std::filesystem::path& path);
// The same from the file's text; errors name `source`.
CameraIntrinsics parse_camera_intrinsics(std::string_view text, const std::string& source);

}  // namespace robustcap::io
