// io::CameraIntrinsics: the camera.json round trip, K for another image size, and the errors.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "cli/cli_runner.h"
#include "robustcap/base/error.h"
#include "robustcap/io/camera_intrinsics.h"

namespace robustcap::io {
namespace {

namespace fs = std::filesystem;
using robustcap::testing::TestDir;

CameraIntrinsics example() {
  CameraIntrinsics c;
  c.K << 912.25, 0.0, 641.5, 0.0, 908.75, 359.25, 0.0, 0.0, 1.0;
  c.width_px = 1280;
  c.height_px = 720;
  c.distortion = {0.0625, -0.125, 0.001, -0.002, 0.03};
  c.reprojection_rms_px = 0.1875;
  c.views = 27;
  c.board = {8, 5, 0.025};
  return c;
}

TEST(CameraIntrinsics, RoundTripsEveryField) {
  TestDir dir("camera_intrinsics");
  const fs::path path = dir / "camera.json";
  const CameraIntrinsics c = example();
  write_camera_intrinsics(path, c);
  const CameraIntrinsics back = read_camera_intrinsics(path);
  EXPECT_EQ(back.K, c.K);
  EXPECT_EQ(back.width_px, 1280);
  EXPECT_EQ(back.height_px, 720);
  EXPECT_EQ(back.distortion, c.distortion);
  EXPECT_EQ(back.reprojection_rms_px, c.reprojection_rms_px);
  EXPECT_EQ(back.views, 27);
  EXPECT_EQ(back.board.inner_cols, 8);
  EXPECT_EQ(back.board.inner_rows, 5);
  EXPECT_EQ(back.board.square_m, 0.025);
}

TEST(CameraIntrinsics, KForAnotherSizeScalesFocalAndCentre) {
  const CameraIntrinsics c = example();
  const Eigen::Matrix3d half = c.K_for(640, 360);
  EXPECT_DOUBLE_EQ(half(0, 0), c.K(0, 0) / 2);
  EXPECT_DOUBLE_EQ(half(1, 1), c.K(1, 1) / 2);
  EXPECT_DOUBLE_EQ(half(0, 2), c.K(0, 2) / 2);
  EXPECT_DOUBLE_EQ(half(1, 2), c.K(1, 2) / 2);
  EXPECT_EQ(half(2, 2), 1.0);
  EXPECT_EQ(c.K_for(1280, 720), c.K);
  EXPECT_THROW((void)c.K_for(0, 720), Error);
}

// Each broken file gives one error that names the file and what was wrong.
TEST(CameraIntrinsics, BrokenFilesAreNamed) {
  TestDir dir("camera_intrinsics");
  const auto expect_error = [&](const std::string& name, const std::string& text, ErrorKind kind,
                                const std::string& part) {
    const fs::path path = dir / name;
    std::ofstream(path) << text;
    try {
      (void)read_camera_intrinsics(path);
      ADD_FAILURE() << name << ": expected an error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), kind) << name << ": " << e.what();
      const std::string what = e.what();
      EXPECT_NE(what.find(path.string() + ": "), std::string::npos) << what;
      EXPECT_NE(what.find(part), std::string::npos) << what;
    }
  };
  const std::string k = R"("K": [[900, 0, 640], [0, 900, 360], [0, 0, 1]])";
  expect_error("not_json.json", "fx=900", ErrorKind::kFormat, "not JSON");
  expect_error("other.json", R"({"format": "robustcap-calibration", "version": 1})", ErrorKind::kFormat,
               "expected \"format\": \"robustcap-camera\"");
  expect_error("no_k.json", R"({"format": "robustcap-camera", "version": 1, "image_size": [1280, 720]})",
               ErrorKind::kFormat, "expected a \"K\" entry");
  expect_error("short_row.json",
               R"({"format": "robustcap-camera", "version": 1, "image_size": [1280, 720], "K": [[900, 0], [0, 900, 360], [0, 0, 1]]})",
               ErrorKind::kFormat, "row 0 of \"K\" to be an array of 3, got 2 entries");
  expect_error("text_size.json", R"({"format": "robustcap-camera", "version": 1, "image_size": ["1280", 720], )" + k + "}",
               ErrorKind::kFormat, "the image width to be an integer, got string");
  expect_error("off_image.json",
               R"({"format": "robustcap-camera", "version": 1, "image_size": [640, 360], "K": [[900, 0, 640.5], [0, 900, 180], [0, 0, 1]]})",
               ErrorKind::kValue, "lies off the 640 x 360 image");
  expect_error("negative_f.json",
               R"({"format": "robustcap-camera", "version": 1, "image_size": [1280, 720], "K": [[-900, 0, 640], [0, 900, 360], [0, 0, 1]]})",
               ErrorKind::kValue, "expected positive focal lengths");
  expect_error("future.json", R"({"format": "robustcap-camera", "version": 2})", ErrorKind::kUnsupported,
               "expected version 1, got 2");
  try {
    (void)read_camera_intrinsics(dir / "absent.json");
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
  }
}

TEST(CameraIntrinsics, WriteRefusesInvalidValues) {
  TestDir dir("camera_intrinsics");
  CameraIntrinsics c = example();
  c.K(1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(write_camera_intrinsics(dir / "nan.json", c), Error);
  EXPECT_FALSE(fs::exists(dir / "nan.json"));
}

}  // namespace
}  // namespace robustcap::io
