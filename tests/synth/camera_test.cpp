// Cameras: the K^-1 convention, the random camera of spec §6.7 and camera files.
#include "robustcap/synth/camera.h"

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "robustcap/base/error.h"
#include "synth/synth_test_util.h"

namespace robustcap::synth {
namespace {

TEST(Camera, PixelAndPlaneAreInverseThroughK) {
  Camera camera = testing::front_camera();
  camera.K(0, 1) = 2.0f;  // skew exercises the full inverse
  camera.K(1, 1) = 1100.0f;
  for (const Vec2f xy : {Vec2f(0.0f, 0.0f), Vec2f(0.3f, -0.2f), Vec2f(-0.9f, 0.5f)}) {
    const Vec2f uv = camera.plane_to_pixel(xy);
    const Vec3f expected = camera.K * Vec3f(xy.x(), xy.y(), 1.0f);
    EXPECT_NEAR(uv.x(), expected.x(), 1e-3f);
    EXPECT_NEAR(uv.y(), expected.y(), 1e-3f);
    EXPECT_TRUE(camera.pixel_to_plane(uv).isApprox(xy, 1e-5f) || (camera.pixel_to_plane(uv) - xy).norm() < 1e-6f);
  }
  EXPECT_TRUE(camera.in_image(camera.pixel_to_plane(Vec2f(0.0f, 0.0f))));
  EXPECT_TRUE(camera.in_image(camera.pixel_to_plane(Vec2f(1919.5f, 1079.5f))));
  EXPECT_FALSE(camera.in_image(camera.pixel_to_plane(Vec2f(1920.5f, 500.0f))));
  EXPECT_FALSE(camera.in_image(camera.pixel_to_plane(Vec2f(500.0f, -0.5f))));
}

TEST(Camera, GravityIsTheWorldDownInTheCameraFrame) {
  const Camera camera = testing::front_camera();
  EXPECT_TRUE(camera.gravity_camera().isApprox(Vec3f(0.0f, 1.0f, 0.0f)));  // y down
}

TEST(RandomCamera, FollowsSpecSixSevenConventions) {
  RandomCameraOptions options;
  options.yaw = {0.0, 0.0};
  options.pitch = {0.0, 0.0};
  options.roll = {0.0, 0.0};
  const std::vector<Vec3f> joints = {Vec3f(1.0f, 1.0f, 2.0f), Vec3f(1.2f, 0.2f, 1.5f), Vec3f(0.8f, 1.6f, 2.5f)};
  const Vec3f origin(1.0f, 0.9f, 2.0f);
  std::mt19937_64 rng(7);
  const Camera camera = random_camera(options, joints, origin, rng);
  // Zero angles: R_CW = R_WC0^T = diag(-1, -1, 1).
  EXPECT_TRUE(camera.camera_R_world.isApprox(Mat3f(Vec3f(-1.0f, -1.0f, 1.0f).asDiagonal())));
  // tau_z is shifted by the nearest joint: the minimum depth is a draw of U(3, 8).
  float min_z = 1e9f;
  for (const Vec3f& j : joints) min_z = std::min(min_z, camera.to_camera(j).z());
  EXPECT_GE(min_z, 3.0f);
  EXPECT_LE(min_z, 8.0f);
  // The origin maps to tau, whose x and y are U(-1, 1).
  const Vec3f tau = camera.to_camera(origin);
  EXPECT_LE(std::abs(tau.x()), 1.0f);
  EXPECT_LE(std::abs(tau.y()), 1.0f);
}

TEST(RandomCamera, IsARotationAndReproducibleFromTheSeed) {
  const RandomCameraOptions options;
  const std::vector<Vec3f> joints = {Vec3f(0.0f, 1.0f, 0.0f), Vec3f(0.5f, 0.1f, 0.3f)};
  std::mt19937_64 a(42), b(42), c(43);
  const Camera ca = random_camera(options, joints, Vec3f::Zero(), a);
  const Camera cb = random_camera(options, joints, Vec3f::Zero(), b);
  const Camera cc = random_camera(options, joints, Vec3f::Zero(), c);
  EXPECT_NO_THROW(ca.validate());
  EXPECT_EQ(ca.camera_R_world, cb.camera_R_world);
  EXPECT_EQ(ca.camera_t_world, cb.camera_t_world);
  EXPECT_FALSE(ca.camera_R_world.isApprox(cc.camera_R_world));
  for (const Vec3f& j : joints) EXPECT_GE(ca.to_camera(j).z(), 3.0f - 1e-5f);
}

TEST(RandomCamera, RejectsReversedRanges) {
  RandomCameraOptions options;
  options.tz_lo = 9.0f;
  EXPECT_THROW(options.validate(), Error);
}

TEST(CameraJson, RoundTrips) {
  Camera camera = testing::front_camera();
  camera.camera_t_world = Vec3f(0.1f, -0.2f, 5.0f);
  const Camera back = camera_from_json(camera_to_json(camera), "mem");
  EXPECT_EQ(back.K, camera.K);
  EXPECT_EQ(back.camera_R_world, camera.camera_R_world);
  EXPECT_EQ(back.camera_t_world, camera.camera_t_world);
  EXPECT_EQ(back.width_px, 1920);
  EXPECT_EQ(back.height_px, 1080);
}

void expect_error(const nlohmann::json& json, ErrorKind kind, const std::string& fragment) {
  try {
    camera_from_json(json, "cam.json");
    FAIL() << "expected an error for " << json.dump();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("cam.json"), std::string::npos) << e.what();
  }
}

TEST(CameraJson, RejectsMalformedFiles) {
  const nlohmann::json good = camera_to_json(testing::front_camera());
  expect_error(nlohmann::json::array(), ErrorKind::kFormat, "expected a JSON object");
  nlohmann::json j = good;
  j.erase("K");
  expect_error(j, ErrorKind::kMissing, "'K'");
  j = good;
  j["R_cw"] = {{1, 0, 0}, {0, 1, 0}};
  expect_error(j, ErrorKind::kShape, "R_cw: expected 3 rows of 3 numbers, got 2 rows");
  j = good;
  j["R_cw"][1] = {0, 1};
  expect_error(j, ErrorKind::kShape, "R_cw row 1");
  j = good;
  j["K"][0][0] = "f";
  expect_error(j, ErrorKind::kFormat, "K[0][0]: expected a number");
  j = good;
  j["R_cw"] = {{2, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  expect_error(j, ErrorKind::kValue, "expected a rotation");
  j = good;
  j["K"][0][0] = -5;
  expect_error(j, ErrorKind::kValue, "positive focal lengths");
  j = good;
  j["K"][2] = {0, 0, 2};
  expect_error(j, ErrorKind::kValue, "last row (0, 0, 1)");
  j = good;
  j["image_size"] = {1920};
  expect_error(j, ErrorKind::kShape, "image_size");
  j = good;
  j["image_size"] = {0, 1080};
  expect_error(j, ErrorKind::kValue, "image size");
  j = good;
  j["t_cw"] = {0, 1};
  expect_error(j, ErrorKind::kShape, "t_cw");
  j = good;
  j.erase("t_cw");
  expect_error(j, ErrorKind::kMissing, "'t_cw'");
}

TEST(CameraJson, ReportsUnreadableAndUnparsableFiles) {
  testing::ScratchDir dir("camera");
  EXPECT_THROW(load_camera_json(dir.path() / "missing.json"), Error);
  const auto bad = dir.path() / "bad.json";
  std::ofstream(bad) << "{\"K\": [[1,0,";
  try {
    load_camera_json(bad);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kFormat);
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos);
  }
  const auto good = dir.path() / "good.json";
  std::ofstream(good) << camera_to_json(testing::front_camera()).dump();
  EXPECT_EQ(load_camera_json(good).camera_R_world, testing::front_camera().camera_R_world);
}

}  // namespace
}  // namespace robustcap::synth
