#include "robustcap/io/camera_intrinsics.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::io {
namespace {

constexpr const char* kFormat = "robustcap-camera";
constexpr int kVersion = 1;

[[noreturn]] void format_error(const std::string& path, const std::string& what) {
  throw Error(ErrorKind::kFormat, path + ": " + what);
}

const nlohmann::json& member(const nlohmann::json& j, const char* key, const std::string& path) {
  const auto it = j.find(key);
  if (it == j.end()) format_error(path, std::string("expected a \"") + key + "\" entry, found none");
  return *it;
}

double number(const nlohmann::json& j, const std::string& what, const std::string& path) {
  if (!j.is_number()) format_error(path, "expected " + what + " to be a number, got " + std::string(j.type_name()));
  return j.get<double>();
}

int integer(const nlohmann::json& j, const std::string& what, const std::string& path) {
  if (!j.is_number_integer()) {
    format_error(path, "expected " + what + " to be an integer, got " + std::string(j.type_name()));
  }
  if (j.is_number_unsigned() ? j.get<std::uint64_t>() > 1000000 : std::abs(j.get<std::int64_t>()) > 1000000) {
    format_error(path, "expected " + what + " to be at most 1000000 in magnitude, got " + j.dump());
  }
  return static_cast<int>(j.get<std::int64_t>());
}

const nlohmann::json& array_of(const nlohmann::json& j, std::size_t n, const std::string& what,
                               const std::string& path) {
  if (!j.is_array() || j.size() != n) {
    format_error(path, "expected " + what + " to be an array of " + std::to_string(n) + ", got " +
                           (j.is_array() ? std::to_string(j.size()) + " entries" : std::string(j.type_name())));
  }
  return j;
}

}  // namespace

void ChessboardSpec::validate() const {
  if (inner_cols < 2 || inner_rows < 2) {
    throw Error(ErrorKind::kValue, "chessboard: expected at least 2 x 2 inner corners, got " +
                                       std::to_string(inner_cols) + " x " + std::to_string(inner_rows));
  }
  if (!(square_m > 0.0) || !std::isfinite(square_m)) {
    throw Error(ErrorKind::kValue, "chessboard: expected a positive square size, got " + std::to_string(square_m) + " m");
  }
}

Eigen::Matrix3d CameraIntrinsics::K_for(int width, int height) const {
  if (width <= 0 || height <= 0) {
    throw Error(ErrorKind::kValue, "camera intrinsics: expected a positive image size, got " + std::to_string(width) +
                                       " x " + std::to_string(height));
  }
  Eigen::Matrix3d scaled = K;
  const double sx = static_cast<double>(width) / width_px;
  const double sy = static_cast<double>(height) / height_px;
  scaled.row(0) *= sx;
  scaled.row(1) *= sy;
  return scaled;
}

void CameraIntrinsics::validate() const {
  const auto fail = [](const std::string& what) { throw Error(ErrorKind::kValue, "camera intrinsics: " + what); };
  if (width_px <= 0 || height_px <= 0) {
    fail("expected a positive image size, got " + std::to_string(width_px) + " x " + std::to_string(height_px));
  }
  if (!K.allFinite()) fail("K has a non-finite entry");
  for (double d : distortion) {
    if (!std::isfinite(d)) fail("a distortion coefficient is not finite");
  }
  if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0)) {
    fail("expected positive focal lengths, got fx " + std::to_string(K(0, 0)) + ", fy " + std::to_string(K(1, 1)));
  }
  if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0) {
    fail("expected K's lower part to be [. . .; 0 . .; 0 0 1]");
  }
  if (K(0, 2) < 0.0 || K(0, 2) > width_px || K(1, 2) < 0.0 || K(1, 2) > height_px) {
    fail("the principal point (" + std::to_string(K(0, 2)) + ", " + std::to_string(K(1, 2)) + ") lies off the " +
         std::to_string(width_px) + " x " + std::to_string(height_px) + " image");
  }
  if (!(reprojection_rms_px >= 0.0) || !std::isfinite(reprojection_rms_px)) fail("the reprojection RMS is not >= 0");
  if (views < 0) fail("negative view count");
  board.validate();
}

void write_camera_intrinsics(const std::filesystem::path& path, const CameraIntrinsics& intrinsics) {
  intrinsics.validate();
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["image_size"] = {intrinsics.width_px, intrinsics.height_px};
  nlohmann::json k = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) k.push_back({intrinsics.K(r, 0), intrinsics.K(r, 1), intrinsics.K(r, 2)});
  j["K"] = k;
  j["distortion"] = intrinsics.distortion;
  j["reprojection_rms_px"] = intrinsics.reprojection_rms_px;
  j["views"] = intrinsics.views;
  j["board"] = {{"inner_corners", {intrinsics.board.inner_cols, intrinsics.board.inner_rows}},
                {"square_m", intrinsics.board.square_m}};
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(ErrorKind::kIo, path.string() + ": cannot open for writing");
  out << j.dump(2) << '\n';
  if (!out.flush()) throw Error(ErrorKind::kIo, path.string() + ": write failed");
}

CameraIntrinsics read_camera_intrinsics(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorKind::kIo, path.string() + ": cannot open for reading");
  std::ostringstream text;
  text << in.rdbuf();
  return parse_camera_intrinsics(text.str(), path.string());
}

CameraIntrinsics parse_camera_intrinsics(std::string_view text, const std::string& path) {
  const nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  if (j.is_discarded()) format_error(path, "expected a JSON camera file, got text that is not JSON");
  if (!j.is_object()) format_error(path, "expected a JSON object, got " + std::string(j.type_name()));
  const nlohmann::json& format = member(j, "format", path);
  if (!format.is_string() || format.get<std::string>() != kFormat) {
    format_error(path, std::string("expected \"format\": \"") + kFormat + "\", got " + format.dump());
  }
  const int version = integer(member(j, "version", path), "\"version\"", path);
  if (version != kVersion) {
    throw Error(ErrorKind::kUnsupported, path + ": expected version " + std::to_string(kVersion) + ", got " +
                                             std::to_string(version));
  }
  CameraIntrinsics c;
  const auto& size = array_of(member(j, "image_size", path), 2, "\"image_size\"", path);
  c.width_px = integer(size[0], "the image width", path);
  c.height_px = integer(size[1], "the image height", path);
  const auto& k = array_of(member(j, "K", path), 3, "\"K\"", path);
  for (int r = 0; r < 3; ++r) {
    const auto& row = array_of(k[r], 3, "row " + std::to_string(r) + " of \"K\"", path);
    for (int col = 0; col < 3; ++col) c.K(r, col) = number(row[col], "K's entries", path);
  }
  if (const auto it = j.find("distortion"); it != j.end()) {
    const auto& d = array_of(*it, 5, "\"distortion\" (k1, k2, p1, p2, k3)", path);
    for (int i = 0; i < 5; ++i) c.distortion[i] = number(d[i], "the distortion coefficients", path);
  }
  if (const auto it = j.find("reprojection_rms_px"); it != j.end()) {
    c.reprojection_rms_px = number(*it, "\"reprojection_rms_px\"", path);
  }
  if (const auto it = j.find("views"); it != j.end()) c.views = integer(*it, "\"views\"", path);
  if (const auto it = j.find("board"); it != j.end()) {
    const auto& corners = array_of(member(*it, "inner_corners", path), 2, "the board's \"inner_corners\"", path);
    c.board.inner_cols = integer(corners[0], "the board's inner corners", path);
    c.board.inner_rows = integer(corners[1], "the board's inner corners", path);
    c.board.square_m = number(member(*it, "square_m", path), "the board's \"square_m\"", path);
  }
  try {
    c.validate();
  } catch (const Error& e) {
    throw Error(e.kind(), path + ": " + e.what());
  }
  return c;
}

}  // namespace robustcap::io
