#include "robustcap/synth/camera.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "random.h"
#include "robustcap/base/error.h"

namespace robustcap::synth {
namespace {

std::string num(double v) {
  std::string s = std::to_string(v);
  return s;
}

void require_range(const char* field, double lo, double hi) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi) {
    throw Error(ErrorKind::kValue, std::string("RandomCameraOptions.") + field +
                                       ": expected a finite range with lo <= hi, got [" + num(lo) + ", " + num(hi) +
                                       "]");
  }
}

Mat3f json_matrix(const nlohmann::json& json, std::string_view source, const char* key) {
  const auto it = json.find(key);
  if (it == json.end()) throw Error(ErrorKind::kMissing, std::string(source) + ": no key '" + key + "'");
  if (!it->is_array() || it->size() != 3) {
    throw Error(ErrorKind::kShape, std::string(source) + ": " + key + ": expected 3 rows of 3 numbers, got " +
                                       (it->is_array() ? std::to_string(it->size()) + " rows" : it->type_name()));
  }
  Mat3f m;
  for (int r = 0; r < 3; ++r) {
    const auto& row = (*it)[r];
    if (!row.is_array() || row.size() != 3) {
      throw Error(ErrorKind::kShape, std::string(source) + ": " + key + " row " + std::to_string(r) +
                                         ": expected 3 numbers, got " +
                                         (row.is_array() ? std::to_string(row.size()) : row.type_name()));
    }
    for (int c = 0; c < 3; ++c) {
      if (!row[c].is_number()) {
        throw Error(ErrorKind::kFormat, std::string(source) + ": " + key + "[" + std::to_string(r) + "][" +
                                            std::to_string(c) + "]: expected a number, got " + row[c].type_name());
      }
      m(r, c) = row[c].get<float>();
    }
  }
  return m;
}

}  // namespace

Vec2f Camera::plane_to_pixel(const Vec2f& xy_plane) const {
  const Vec3f uvw = K * Vec3f(xy_plane.x(), xy_plane.y(), 1.0f);
  return {uvw.x() / uvw.z(), uvw.y() / uvw.z()};
}

Vec2f Camera::pixel_to_plane(const Vec2f& uv_px) const {
  const Vec3f xyw = K.inverse() * Vec3f(uv_px.x(), uv_px.y(), 1.0f);
  return {xyw.x() / xyw.z(), xyw.y() / xyw.z()};
}

bool Camera::in_image(const Vec2f& xy_plane) const {
  const Vec2f uv = plane_to_pixel(xy_plane);
  return uv.x() >= 0.0f && uv.x() < static_cast<float>(width_px) && uv.y() >= 0.0f &&
         uv.y() < static_cast<float>(height_px);
}

void Camera::validate() const {
  if (!K.allFinite() || !camera_R_world.allFinite() || !camera_t_world.allFinite()) {
    throw Error(ErrorKind::kValue, "camera: expected finite K, R_cw and t_cw, got a NaN or infinity");
  }
  if (!(K(0, 0) > 0.0f) || !(K(1, 1) > 0.0f)) {
    throw Error(ErrorKind::kValue, "camera: K: expected positive focal lengths, got fx = " + num(K(0, 0)) +
                                       ", fy = " + num(K(1, 1)));
  }
  if (K(1, 0) != 0.0f || K(2, 0) != 0.0f || K(2, 1) != 0.0f || K(2, 2) != 1.0f) {
    throw Error(ErrorKind::kValue, "camera: K: expected an upper-triangular matrix with last row (0, 0, 1), got row 2 = (" +
                                       num(K(2, 0)) + ", " + num(K(2, 1)) + ", " + num(K(2, 2)) + ")");
  }
  if (width_px <= 0 || height_px <= 0) {
    throw Error(ErrorKind::kValue, "camera: image size: expected positive width and height, got " +
                                       std::to_string(width_px) + "x" + std::to_string(height_px));
  }
  const float orthogonality = (camera_R_world.transpose() * camera_R_world - Mat3f::Identity()).norm();
  const float det = camera_R_world.determinant();
  if (orthogonality > 1e-3f || std::abs(det - 1.0f) > 1e-3f) {
    throw Error(ErrorKind::kValue, "camera: R_cw: expected a rotation (R^T R = I, det = 1), got |R^T R - I| = " +
                                       num(orthogonality) + ", det = " + num(det));
  }
}

Mat3f intrinsics_for_image(int width_px, int height_px, double focal_px) {
  Mat3f K = Mat3f::Identity();
  K(0, 0) = K(1, 1) = static_cast<float>(focal_px);
  K(0, 2) = 0.5f * static_cast<float>(width_px);
  K(1, 2) = 0.5f * static_cast<float>(height_px);
  return K;
}

Camera camera_from_json(const nlohmann::json& json, std::string_view source) {
  if (!json.is_object()) {
    throw Error(ErrorKind::kFormat, std::string(source) + ": expected a JSON object, got " + json.type_name());
  }
  Camera camera;
  camera.K = json_matrix(json, source, "K");
  camera.camera_R_world = json_matrix(json, source, "R_cw");
  const auto t = json.find("t_cw");
  if (t == json.end()) throw Error(ErrorKind::kMissing, std::string(source) + ": no key 't_cw'");
  if (!t->is_array() || t->size() != 3 || !(*t)[0].is_number() || !(*t)[1].is_number() || !(*t)[2].is_number()) {
    throw Error(ErrorKind::kShape, std::string(source) + ": t_cw: expected 3 numbers, got " + t->dump());
  }
  camera.camera_t_world = Vec3f((*t)[0].get<float>(), (*t)[1].get<float>(), (*t)[2].get<float>());
  const auto size = json.find("image_size");
  if (size == json.end()) throw Error(ErrorKind::kMissing, std::string(source) + ": no key 'image_size'");
  if (!size->is_array() || size->size() != 2 || !(*size)[0].is_number_integer() || !(*size)[1].is_number_integer()) {
    throw Error(ErrorKind::kShape,
                std::string(source) + ": image_size: expected [width, height] integers, got " + size->dump());
  }
  camera.width_px = (*size)[0].get<int>();
  camera.height_px = (*size)[1].get<int>();
  try {
    camera.validate();
  } catch (const Error& e) {
    throw Error(e.kind(), std::string(source) + ": " + e.what());
  }
  return camera;
}

Camera load_camera_json(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorKind::kIo, path.string() + ": cannot open the camera file");
  nlohmann::json json;
  try {
    in >> json;
  } catch (const nlohmann::json::parse_error& e) {
    throw Error(ErrorKind::kFormat, path.string() + ": expected JSON, got a parse error at byte " +
                                        std::to_string(e.byte));
  }
  return camera_from_json(json, path.string());
}

nlohmann::json camera_to_json(const Camera& camera) {
  const auto rows = [](const Mat3f& m) {
    nlohmann::json j = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) j.push_back({m(r, 0), m(r, 1), m(r, 2)});
    return j;
  };
  return {{"K", rows(camera.K)},
          {"image_size", {camera.width_px, camera.height_px}},
          {"R_cw", rows(camera.camera_R_world)},
          {"t_cw", {camera.camera_t_world.x(), camera.camera_t_world.y(), camera.camera_t_world.z()}}};
}

void RandomCameraOptions::validate() const {
  require_range("yaw", yaw.lo, yaw.hi);
  require_range("pitch", pitch.lo, pitch.hi);
  require_range("roll", roll.lo, roll.hi);
  require_range("tx", tx_lo, tx_hi);
  require_range("ty", ty_lo, ty_hi);
  require_range("tz", tz_lo, tz_hi);
  if (width_px <= 0 || height_px <= 0 || !(focal_px > 0) || !std::isfinite(focal_px)) {
    throw Error(ErrorKind::kValue, "RandomCameraOptions: expected a positive image size and focal length, got " +
                                       std::to_string(width_px) + "x" + std::to_string(height_px) + ", f = " +
                                       num(focal_px));
  }
}

Camera random_camera(const RandomCameraOptions& options, std::span<const Vec3f> joints_world,
                     const Vec3f& world_origin, std::mt19937_64& rng) {
  options.validate();
  const Mat3f world_R_camera0 = Vec3f(-1.0f, -1.0f, 1.0f).asDiagonal();
  const Mat3f camera0_R_camera = math::random_rotation<float>(options.yaw, options.pitch, options.roll, rng);
  Camera camera;
  camera.camera_R_world = (world_R_camera0 * camera0_R_camera).transpose();
  Vec3f tau(static_cast<float>(detail::uniform(rng, options.tx_lo, options.tx_hi)),
            static_cast<float>(detail::uniform(rng, options.ty_lo, options.ty_hi)),
            static_cast<float>(detail::uniform(rng, options.tz_lo, options.tz_hi)));
  float min_z = std::numeric_limits<float>::infinity();
  for (const Vec3f& p : joints_world) min_z = std::min(min_z, (camera.camera_R_world * (p - world_origin)).z());
  if (std::isfinite(min_z)) tau.z() -= min_z;
  camera.camera_t_world = tau - camera.camera_R_world * world_origin;
  camera.width_px = options.width_px;
  camera.height_px = options.height_px;
  camera.K = intrinsics_for_image(options.width_px, options.height_px, options.focal_px);
  return camera;
}

void FramingCameraOptions::validate() const {
  if (width_px <= 0 || height_px <= 0)
    throw Error(ErrorKind::kValue, "FramingCameraOptions: expected a positive image size, got " + std::to_string(width_px) +
                                       "x" + std::to_string(height_px));
  if (!(focal_px > 0)) throw Error(ErrorKind::kValue, "FramingCameraOptions.focal_px: expected > 0, got " + std::to_string(focal_px));
  if (!(min_distance_m > 0) || !(distance_step_m > 0) || !(max_distance_m >= min_distance_m))
    throw Error(ErrorKind::kValue, "FramingCameraOptions: expected 0 < min_distance_m <= max_distance_m and a positive step");
  if (!(margin > 0 && margin <= 1))
    throw Error(ErrorKind::kValue, "FramingCameraOptions.margin: expected a value in (0, 1], got " + std::to_string(margin));
}

Camera framing_camera(std::span<const Vec3f> joints_world, const Mat3f& world_R_root0,
                      const FramingCameraOptions& options) {
  options.validate();
  constexpr int kJoints = 24;
  if (joints_world.size() < kJoints || joints_world.size() % kJoints != 0)
    throw Error(ErrorKind::kValue, "framing_camera: expected frames x 24 joints, got " + std::to_string(joints_world.size()));
  const std::size_t frames = joints_world.size() / kJoints;
  Vec3f centre = Vec3f::Zero();
  for (std::size_t t = 0; t < frames; ++t) centre += joints_world[t * kJoints];
  centre /= static_cast<float>(frames);
  Vec3f facing = world_R_root0 * Vec3f::UnitZ();
  facing.y() = 0.0f;
  if (facing.norm() < 1e-3f) facing = Vec3f::UnitZ();  // lying down at frame 0: any side will do
  facing.normalize();

  Camera camera;
  camera.K = intrinsics_for_image(options.width_px, options.height_px, options.focal_px);
  camera.width_px = options.width_px;
  camera.height_px = options.height_px;
  // Camera axes in the world (OpenCV): z forward = toward the subject, y down, x = y cross z.
  const Vec3f z_axis = -facing;
  const Vec3f y_axis(0.0f, -1.0f, 0.0f);
  camera.camera_R_world.row(0) = y_axis.cross(z_axis);
  camera.camera_R_world.row(1) = y_axis;
  camera.camera_R_world.row(2) = z_axis;

  const float half_w = options.margin * static_cast<float>(options.width_px / 2.0 / options.focal_px);
  const float half_h = options.margin * static_cast<float>(options.height_px / 2.0 / options.focal_px);
  for (float distance = options.min_distance_m;; distance += options.distance_step_m) {
    camera.camera_t_world = -(camera.camera_R_world * (centre + facing * distance));
    bool inside = true;
    for (const Vec3f& p_world : joints_world) {
      const Vec3f p = camera.to_camera(p_world);
      if (p.z() < 1.0f || std::abs(p.x() / p.z()) > half_w || std::abs(p.y() / p.z()) > half_h) {
        inside = false;
        break;
      }
    }
    if (inside || distance + options.distance_step_m > options.max_distance_m) break;
  }
  camera.validate();
  return camera;
}

}  // namespace robustcap::synth
