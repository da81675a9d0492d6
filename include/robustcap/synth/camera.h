#pragma once
// Pinhole cameras for synthesis: a fixed camera from a file, or the random camera of spec §6.7.
//
// The camera frame is OpenCV's (x right, y down, z forward). A world point maps to the camera as
// p_camera = camera_R_world p_world + camera_t_world, then to the z = 1 plane as (X/Z, Y/Z) and to
// pixels as K (X/Z, Y/Z, 1). kp2d files hold z = 1-plane coordinates (K^-1 applied, spec §4.3).
#include <Eigen/Core>
#include <filesystem>
#include <random>
#include <span>
#include <string_view>

#include <nlohmann/json_fwd.hpp>

#include "robustcap/math/rotation.h"

namespace robustcap::synth {

using math::Mat3f;
using math::Vec3f;
using Vec2f = Eigen::Vector2f;

struct Camera {
  Mat3f K = Mat3f::Identity();                  // intrinsics, pixels: [[fx,0,cx],[0,fy,cy],[0,0,1]]
  int width_px = 1920;                          // image size, pixels
  int height_px = 1080;
  Mat3f camera_R_world = Mat3f::Identity();     // R_CW
  Vec3f camera_t_world = Vec3f::Zero();         // t_CW, metres

  Vec3f to_camera(const Vec3f& p_world) const { return camera_R_world * p_world + camera_t_world; }
  // Pixel <-> z = 1 plane.
  Vec2f plane_to_pixel(const Vec2f& xy_plane) const;
  Vec2f pixel_to_plane(const Vec2f& uv_px) const;
  // True when the z = 1-plane point falls inside [0, width) x [0, height) pixels.
  bool in_image(const Vec2f& xy_plane) const;
  // Unit gravity direction ("down") in the camera frame: camera_R_world (0, -1, 0).
  Vec3f gravity_camera() const { return camera_R_world * Vec3f(0.0f, -1.0f, 0.0f); }
  // Throws robustcap::Error(kValue) naming the field: positive focal lengths, K's last row (0,0,1),
  // a positive image size, camera_R_world a rotation, everything finite.
  void validate() const;
};

// A camera with focal length `focal_px` and the principal point at the image centre.
Mat3f intrinsics_for_image(int width_px, int height_px, double focal_px);

// Camera JSON file:
//   {"K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "image_size": [width, height],
//    "R_cw": [[...],[...],[...]], "t_cw": [x, y, z]}
// Throws robustcap::Error naming the file and the key ("cam.json: R_cw: expected 3x3 numbers, got 2 rows").
Camera camera_from_json(const nlohmann::json& json, std::string_view source);
Camera load_camera_json(const std::filesystem::path& path);
nlohmann::json camera_to_json(const Camera& camera);

struct RandomCameraOptions {
  // Spec §6.7 step 2: R_CW = (R_WC0 R_C0C)^T, R_WC0 = diag(-1,-1,1), R_C0C = R_Y(yaw) R_X(pitch) R_Z(roll).
  math::AngleRangeDeg yaw{-180.0, 180.0};   // degrees; rnn4 uses +-180, rnn6 +-90
  math::AngleRangeDeg pitch{-30.0, 30.0};   // degrees
  math::AngleRangeDeg roll{-5.0, 5.0};      // degrees
  // Spec §6.7 step 4: tau = (U(x), U(y), U(z)), then tau_z -= min over frames and joints of Jc_z so
  // the whole body stays in front of the camera.
  float tx_lo = -1.0f, tx_hi = 1.0f;        // metres
  float ty_lo = -1.0f, ty_hi = 1.0f;        // metres
  float tz_lo = 3.0f, tz_hi = 8.0f;         // metres
  // Intrinsics of the virtual image (spec §6.7 works on the z = 1 plane and has none; these bound the
  // image for "person out of view" failures). A 1920x1080 image as AIST++ and TotalCapture.
  int width_px = 1920;
  int height_px = 1080;
  double focal_px = 1000.0;                 // principal point at the image centre
  void validate() const;
};

// A fixed, level camera as a user sets up a webcam: on the side the subject faces at frame 0, at
// the subject's mean root height, looking horizontally at the mean root position, moved back from
// min_distance_m in steps until every given joint of every frame projects inside `margin` of the
// image (or max_distance_m is reached). `demo`, `benchmark` and the evaluation suites use it.
struct FramingCameraOptions {
  int width_px = 1920;              // image size
  int height_px = 1080;
  double focal_px = 1000.0;         // principal point at the image centre
  float min_distance_m = 4.0f;      // a typical webcam-to-person distance in the paper's setups
  float distance_step_m = 0.5f;
  float max_distance_m = 30.0f;
  float margin = 0.9f;              // joints stay within this fraction of the half-image
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};
// `joints_world`: frames x 24 joint positions (Y-up world); `world_R_root0`: the root orientation at
// frame 0 (SMPL's body faces its root frame's +z). Throws kValue for an empty joint list.
Camera framing_camera(std::span<const Vec3f> joints_world, const Mat3f& world_R_root0,
                      const FramingCameraOptions& options = {});

// Spec §6.7 steps 2 and 4 as one camera in the motion's own world: positions are taken relative to
// `world_origin` (the first-frame root of the whole sequence, step 1), so
// p_camera = R_CW (p_world - world_origin) + tau. `joints_world` are the joints whose minimum camera
// depth shifts tau_z (all frames and joints of the clip). Draws from `rng` in a fixed order: yaw,
// pitch, roll (math::random_rotation), then tau x, y, z.
Camera random_camera(const RandomCameraOptions& options, std::span<const Vec3f> joints_world,
                     const Vec3f& world_origin, std::mt19937_64& rng);

}  // namespace robustcap::synth
