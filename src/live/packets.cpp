#include "robustcap/live/packets.h"

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <nlohmann/json.hpp>

namespace robustcap::live {
namespace {

constexpr float kRotationTolerance = 1e-3f;  // the estimator's frame check
constexpr float kQuaternionTolerance = 1e-2f;

// Little-endian loads and stores (the wire format is little-endian whatever the host).
template <typename T> T load_le(const std::uint8_t* p) noexcept {
  std::uint8_t b[sizeof(T)];
  for (std::size_t k = 0; k < sizeof(T); ++k) b[k] = p[k];
  if constexpr (std::endian::native == std::endian::big)
    for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}
template <typename T> void store_le(std::uint8_t* p, T v) noexcept {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if constexpr (std::endian::native == std::endian::big)
    for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
  for (std::size_t k = 0; k < sizeof(T); ++k) p[k] = b[k];
}

Status check_rotation(const Mat3f& R, int imu) noexcept {
  if (!R.allFinite()) return Status::failure(ErrorKind::kValue, "imu %d R: expected finite values, got a NaN or inf", imu);
  const float orth = (R.transpose() * R - Mat3f::Identity()).cwiseAbs().maxCoeff();
  const float det = R.determinant();
  if (orth > kRotationTolerance || std::abs(det - 1.0f) > kRotationTolerance)
    return Status::failure(ErrorKind::kValue,
                           "imu %d R: expected a rotation matrix (|R^T R - I| <= 1e-3, det 1), got %.3g, det %.3g", imu,
                           static_cast<double>(orth), static_cast<double>(det));
  return {};
}

Status check_imu(const ImuPacket& imu) noexcept {
  for (int i = 0; i < body::kNumImus; ++i) {
    if (!imu.present[i]) continue;
    if (imu.kind == ImuFrameKind::kCamera) {
      if (Status s = check_rotation(imu.camera_R_bone[i], i); !s) return s;
      if (!imu.acc_camera[i].allFinite())
        return Status::failure(ErrorKind::kValue, "imu %d acc: expected finite values, got a NaN or inf", i);
    } else {
      const Vec4f& q = imu.raw.inertial_q_sensor[i];
      if (!q.allFinite() || !imu.raw.acc_inertial[i].allFinite())
        return Status::failure(ErrorKind::kValue, "imu %d: expected finite values, got a NaN or inf", i);
      if (std::abs(q.norm() - 1.0f) > kQuaternionTolerance)
        return Status::failure(ErrorKind::kValue, "imu %d quat: expected a unit quaternion, got norm %.3g", i,
                               static_cast<double>(q.norm()));
    }
  }
  return {};
}

Status check_keypoints(const Keypoints& kp) noexcept {
  for (int n = 0; n < body::kNumLandmarks; ++n) {
    for (int d = 0; d < 3; ++d)
      if (!std::isfinite(kp[n][d]))
        return Status::failure(ErrorKind::kValue, "landmark %d: expected finite values, got a NaN or inf", n);
    if (kp[n][2] < 0.0f || kp[n][2] > 1.0f)
      return Status::failure(ErrorKind::kValue, "landmark %d: expected a visibility in [0,1], got %g", n,
                             static_cast<double>(kp[n][2]));
  }
  return {};
}

Status check_session(const Mat3f& R) noexcept {
  if (Status s = check_rotation(R, -1); !s)
    return Status::failure(ErrorKind::kValue, "camera_R_model: expected a rotation matrix");
  return {};
}

// ---- binary ----

Status parse_binary(std::span<const std::uint8_t> b, Packet& out) noexcept {
  if (b.size() < kBinaryHeaderBytes)
    return Status::failure(ErrorKind::kFormat, "binary packet: expected at least 20 bytes, got %zu", b.size());
  const std::uint8_t type = b[4], flags = b[5];
  const std::uint16_t subject = load_le<std::uint16_t>(&b[6]);
  const std::uint32_t sequence = load_le<std::uint32_t>(&b[8]);
  const std::int64_t t_ns = load_le<std::int64_t>(&b[12]);
  const std::uint8_t* p = b.data() + kBinaryHeaderBytes;
  const auto f32 = [&p]() noexcept {
    const float v = load_le<float>(p);
    p += 4;
    return v;
  };
  if (type == static_cast<std::uint8_t>(PacketType::kImu)) {
    const bool inertial = flags & 1u;
    const std::size_t want = inertial ? kBinaryImuInertialBytes : kBinaryImuCameraBytes;
    if (b.size() != want)
      return Status::failure(ErrorKind::kFormat, "binary %s IMU packet: expected %zu bytes, got %zu",
                             inertial ? "inertial" : "camera", want, b.size());
    const std::uint8_t mask = *p;
    if (mask & 0xC0u) return Status::failure(ErrorKind::kFormat, "binary IMU packet: present mask 0x%02x has bits above IMU 5", mask);
    p += 4;
    ImuPacket& imu = out.imu;
    imu.kind = inertial ? ImuFrameKind::kInertial : ImuFrameKind::kCamera;
    for (int i = 0; i < body::kNumImus; ++i) {
      imu.present[i] = (mask >> i) & 1u;
      imu.raw.present[i] = imu.present[i];
      if (inertial) {
        for (int k = 0; k < 4; ++k) imu.raw.inertial_q_sensor[i][k] = f32();
        for (int k = 0; k < 3; ++k) imu.raw.acc_inertial[i][k] = f32();
      } else {
        for (int k = 0; k < 9; ++k) imu.camera_R_bone[i](k / 3, k % 3) = f32();
        for (int k = 0; k < 3; ++k) imu.acc_camera[i][k] = f32();
      }
    }
    if (Status s = check_imu(imu); !s) return s;
  } else if (type == static_cast<std::uint8_t>(PacketType::kKeypoints)) {
    if (b.size() != kBinaryKeypointBytes)
      return Status::failure(ErrorKind::kFormat, "binary keypoint packet: expected %zu bytes, got %zu", kBinaryKeypointBytes, b.size());
    for (auto& lm : out.keypoints)
      for (float& v : lm) v = f32();
    if (Status s = check_keypoints(out.keypoints); !s) return s;
  } else if (type == static_cast<std::uint8_t>(PacketType::kSession)) {
    if (b.size() != kBinarySessionBytes)
      return Status::failure(ErrorKind::kFormat, "binary session packet: expected %zu bytes, got %zu", kBinarySessionBytes, b.size());
    for (int k = 0; k < 9; ++k) out.camera_R_model(k / 3, k % 3) = f32();
    if (Status s = check_session(out.camera_R_model); !s) return s;
  } else {
    return Status::failure(ErrorKind::kFormat, "binary packet: expected type 1, 2 or 3, got %u", type);
  }
  out.type = static_cast<PacketType>(type);
  out.subject = subject;
  out.sequence = sequence;
  out.t_ns = t_ns;
  return {};
}

void write_header(const Packet& p, PacketType type, std::uint8_t flags, std::uint8_t* o) noexcept {
  std::memcpy(o, kBinaryMagic.data(), 4);
  o[4] = static_cast<std::uint8_t>(type);
  o[5] = flags;
  store_le<std::uint16_t>(o + 6, p.subject);
  store_le<std::uint32_t>(o + 8, p.sequence);
  store_le<std::int64_t>(o + 12, p.t_ns);
}

// ---- JSON ----

using Json = nlohmann::json;

// Reads a flat array of exactly n finite-or-not numbers (finiteness is checked by the callers).
bool read_numbers(const Json& j, float* v, std::size_t n) noexcept {
  if (!j.is_array() || j.size() != n) return false;
  for (std::size_t k = 0; k < n; ++k) {
    if (!j[k].is_number()) return false;
    v[k] = static_cast<float>(j[k].get<double>());
  }
  return true;
}
// A 3x3 given as [[3],[3],[3]] or as 9 numbers.
bool read_matrix(const Json& j, Mat3f& R) noexcept {
  float v[9];
  if (j.is_array() && j.size() == 3) {
    for (int r = 0; r < 3; ++r)
      if (!read_numbers(j[r], v + 3 * r, 3)) return false;
  } else if (!read_numbers(j, v, 9)) {
    return false;
  }
  for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = v[k];
  return true;
}

template <typename T> bool read_integer(const Json& obj, const char* key, T& v) noexcept {
  const auto it = obj.find(key);
  if (it == obj.end()) return true;  // optional, keeps the default
  if (!it->is_number_integer()) return false;
  v = static_cast<T>(it->get<std::int64_t>());
  return true;
}

Status parse_json(std::span<const std::uint8_t> b, Packet& out) noexcept {
  const char* begin = reinterpret_cast<const char*>(b.data());
  Json j;
  try {
    // allow_exceptions = false: a syntax error gives a discarded value; only allocation can throw.
    j = Json::parse(begin, begin + b.size(), nullptr, false);
  } catch (...) {
    return Status::failure(ErrorKind::kFormat, "JSON packet: could not be parsed");
  }
  if (j.is_discarded() || !j.is_object()) return Status::failure(ErrorKind::kFormat, "JSON packet: expected an object");
  const auto type_it = j.find("type");
  if (type_it == j.end() || !type_it->is_string())
    return Status::failure(ErrorKind::kFormat, "JSON packet: expected a \"type\" string");
  const std::string& type = type_it->get_ref<const std::string&>();
  std::uint16_t subject = 0;
  std::uint32_t sequence = 0;
  std::int64_t t_ns = 0;
  if (!read_integer(j, "subject", subject) || !read_integer(j, "seq", sequence) || !read_integer(j, "t_ns", t_ns))
    return Status::failure(ErrorKind::kFormat, "JSON packet: subject, seq and t_ns must be integers");
  const auto sub_it = j.find("subject");
  if (sub_it != j.end() && (sub_it->get<std::int64_t>() < 0 || sub_it->get<std::int64_t>() > 65535))
    return Status::failure(ErrorKind::kValue, "JSON packet: subject: expected 0..65535");
  if (type == "imu") {
    const auto frame_it = j.find("frame");
    const bool inertial = frame_it != j.end() && frame_it->is_string() && frame_it->get_ref<const std::string&>() == "inertial";
    if (frame_it != j.end() && !inertial &&
        !(frame_it->is_string() && frame_it->get_ref<const std::string&>() == "camera"))
      return Status::failure(ErrorKind::kFormat, "JSON IMU packet: frame: expected \"camera\" or \"inertial\"");
    const auto rot_it = j.find(inertial ? "quat" : "R");
    const auto acc_it = j.find("acc");
    if (rot_it == j.end() || acc_it == j.end() || !rot_it->is_array() || !acc_it->is_array() ||
        rot_it->size() != body::kNumImus || acc_it->size() != body::kNumImus)
      return Status::failure(ErrorKind::kFormat, "JSON IMU packet: expected \"%s\" and \"acc\" with 6 entries each",
                             inertial ? "quat" : "R");
    ImuPacket& imu = out.imu;
    imu.kind = inertial ? ImuFrameKind::kInertial : ImuFrameKind::kCamera;
    for (int i = 0; i < body::kNumImus; ++i) {
      const Json& r = (*rot_it)[i];
      const Json& a = (*acc_it)[i];
      imu.present[i] = !r.is_null();
      imu.raw.present[i] = imu.present[i];
      if (!imu.present[i]) continue;
      bool ok;
      if (inertial) {
        ok = read_numbers(r, imu.raw.inertial_q_sensor[i].data(), 4) && read_numbers(a, imu.raw.acc_inertial[i].data(), 3);
      } else {
        ok = read_matrix(r, imu.camera_R_bone[i]) && read_numbers(a, imu.acc_camera[i].data(), 3);
      }
      if (!ok) return Status::failure(ErrorKind::kFormat, "JSON IMU packet: imu %d: expected %s and 3 numbers", i,
                                      inertial ? "4 numbers (w,x,y,z)" : "a 3x3 matrix");
    }
    if (Status s = check_imu(imu); !s) return s;
    out.type = PacketType::kImu;
  } else if (type == "keypoints") {
    const auto lm_it = j.find("landmarks");
    if (lm_it == j.end() || !lm_it->is_array() || lm_it->size() != body::kNumLandmarks)
      return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: expected \"landmarks\" with 33 entries");
    for (int n = 0; n < body::kNumLandmarks; ++n)
      if (!read_numbers((*lm_it)[n], out.keypoints[n].data(), 3))
        return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: landmark %d: expected 3 numbers", n);
    const auto space_it = j.find("space");
    const bool normalized = space_it != j.end() && space_it->is_string() && space_it->get_ref<const std::string&>() == "normalized";
    if (normalized) {
      Mat3f K;
      float size[2];
      const auto K_it = j.find("K");
      const auto size_it = j.find("image_size");
      if (K_it == j.end() || size_it == j.end() || !read_matrix(*K_it, K) || !read_numbers(*size_it, size, 2))
        return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: space \"normalized\" needs \"K\" (3x3) and \"image_size\" [w,h]");
      if (!K.allFinite() || !(K(0, 0) > 0) || !(K(1, 1) > 0) || !(size[0] > 0) || !(size[1] > 0) || !std::isfinite(size[0]) ||
          !std::isfinite(size[1]))
        return Status::failure(ErrorKind::kValue, "JSON keypoint packet: K and image_size: expected positive focal lengths and size");
      // Image-normalised -> pixels -> z = 1 plane (spec §10.5: (x, y) := K^-1 (u, v, 1)).
      for (auto& lm : out.keypoints) {
        const float u = lm[0] * size[0], v = lm[1] * size[1];
        const float y = (v - K(1, 2)) / K(1, 1);
        const float x = (u - K(0, 2) - K(0, 1) * y) / K(0, 0);
        lm[0] = x;
        lm[1] = y;
      }
    } else if (space_it != j.end() && !(space_it->is_string() && space_it->get_ref<const std::string&>() == "plane")) {
      return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: space: expected \"plane\" or \"normalized\"");
    }
    if (Status s = check_keypoints(out.keypoints); !s) return s;
    out.type = PacketType::kKeypoints;
  } else if (type == "session") {
    const auto it = j.find("camera_R_model");
    if (it == j.end() || !read_matrix(*it, out.camera_R_model))
      return Status::failure(ErrorKind::kFormat, "JSON session packet: expected \"camera_R_model\" (3x3)");
    if (Status s = check_session(out.camera_R_model); !s) return s;
    out.type = PacketType::kSession;
  } else {
    return Status::failure(ErrorKind::kFormat, "JSON packet: type: expected \"imu\", \"keypoints\" or \"session\"");
  }
  out.subject = subject;
  out.sequence = sequence;
  out.t_ns = t_ns;
  return {};
}

// ---- the authors' ASCII ----

// Reads exactly n comma-separated floats from [p, end).
bool ascii_field(const char* p, const char* end, float* v, int n) noexcept {
  for (int k = 0; k < n; ++k) {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) ++p;
    if (p < end && *p == '+') ++p;
    const auto r = std::from_chars(p, end, v[k]);
    if (r.ec != std::errc()) return false;
    p = r.ptr;
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) ++p;
    if (k + 1 < n) {
      if (p >= end || *p != ',') return false;
      ++p;
    }
  }
  return p == end;
}

Status parse_authors(std::span<const std::uint8_t> b, Packet& out) noexcept {
  const char* s = reinterpret_cast<const char*>(b.data());
  const char* end = s + b.size();
  const char* cuts[5] = {s, nullptr, nullptr, nullptr, end};
  int found = 0;
  for (const char* p = s; p < end; ++p)
    if (*p == '#') {
      if (found == 3) return Status::failure(ErrorKind::kFormat, "ASCII packet: expected 4 '#'-separated fields, got more");
      cuts[++found] = p;
    }
  if (found != 3) return Status::failure(ErrorKind::kFormat, "ASCII packet: expected 4 '#'-separated fields, got %d", found + 1);
  static constexpr int kCounts[4] = {33 * 3, 6 * 9, 6 * 3, 9};
  static constexpr const char* kNames[4] = {"UV", "ORI", "ACC", "RCM"};
  float v[33 * 3];
  for (int f = 0; f < 4; ++f) {
    const char* a = f == 0 ? cuts[0] : cuts[f] + 1;
    if (!ascii_field(a, cuts[f + 1], v, kCounts[f]))
      return Status::failure(ErrorKind::kFormat, "ASCII packet: %s: expected %d comma-separated numbers", kNames[f], kCounts[f]);
    switch (f) {
      case 0:
        for (int n = 0; n < 33; ++n)
          for (int d = 0; d < 3; ++d) out.keypoints[n][d] = v[n * 3 + d];
        break;
      case 1:
        for (int i = 0; i < 6; ++i)
          for (int k = 0; k < 9; ++k) out.imu.camera_R_bone[i](k / 3, k % 3) = v[i * 9 + k];
        break;
      case 2:
        for (int i = 0; i < 6; ++i)
          for (int d = 0; d < 3; ++d) out.imu.acc_camera[i][d] = v[i * 3 + d];
        break;
      default:
        for (int k = 0; k < 9; ++k) out.camera_R_model(k / 3, k % 3) = v[k];
    }
  }
  out.imu.kind = ImuFrameKind::kCamera;
  out.imu.present.fill(true);
  if (Status st = check_imu(out.imu); !st) return st;
  if (Status st = check_keypoints(out.keypoints); !st) return st;
  if (Status st = check_session(out.camera_R_model); !st) return st;
  out.type = PacketType::kAuthorsFrame;
  out.subject = 0;
  out.sequence = 0;
  out.t_ns = 0;
  return {};
}

void append_floats(std::string& s, const float* v, int n) {
  char buf[32];
  for (int k = 0; k < n; ++k) {
    std::snprintf(buf, sizeof buf, "%s%.9g", k ? "," : "", static_cast<double>(v[k]));
    s += buf;
  }
}

std::string header_json(const char* type, const Packet& p) {
  return std::string("{\"type\":\"") + type + "\",\"subject\":" + std::to_string(p.subject) +
         ",\"seq\":" + std::to_string(p.sequence) + ",\"t_ns\":" + std::to_string(p.t_ns);
}

}  // namespace

Status parse_packet(std::span<const std::uint8_t> bytes, Packet& out) noexcept {
  if (bytes.empty()) return Status::failure(ErrorKind::kFormat, "packet: empty");
  if (bytes.size() >= 4 && std::memcmp(bytes.data(), kBinaryMagic.data(), 4) == 0) return parse_binary(bytes, out);
  std::size_t k = 0;
  while (k < bytes.size() && (bytes[k] == ' ' || bytes[k] == '\n' || bytes[k] == '\r' || bytes[k] == '\t')) ++k;
  if (k < bytes.size() && bytes[k] == '{') return parse_json(bytes, out);
  return parse_authors(bytes, out);
}

std::size_t encode_imu_binary(const Packet& p, std::span<std::uint8_t> out) noexcept {
  const bool inertial = p.imu.kind == ImuFrameKind::kInertial;
  const std::size_t size = inertial ? kBinaryImuInertialBytes : kBinaryImuCameraBytes;
  if (out.size() < size) return 0;
  std::uint8_t* o = out.data();
  write_header(p, PacketType::kImu, inertial ? 1 : 0, o);
  std::uint8_t mask = 0;
  for (int i = 0; i < body::kNumImus; ++i) mask |= static_cast<std::uint8_t>(p.imu.present[i] ? 1u << i : 0u);
  o[20] = mask;
  o[21] = o[22] = o[23] = 0;
  std::uint8_t* q = o + 24;
  const auto put = [&q](float v) noexcept {
    store_le<float>(q, v);
    q += 4;
  };
  for (int i = 0; i < body::kNumImus; ++i) {
    const bool on = p.imu.present[i];
    if (inertial) {
      for (int k = 0; k < 4; ++k) put(on ? p.imu.raw.inertial_q_sensor[i][k] : 0.0f);
      for (int k = 0; k < 3; ++k) put(on ? p.imu.raw.acc_inertial[i][k] : 0.0f);
    } else {
      for (int k = 0; k < 9; ++k) put(on ? p.imu.camera_R_bone[i](k / 3, k % 3) : 0.0f);
      for (int k = 0; k < 3; ++k) put(on ? p.imu.acc_camera[i][k] : 0.0f);
    }
  }
  return size;
}

std::size_t encode_keypoints_binary(const Packet& p, std::span<std::uint8_t> out) noexcept {
  if (out.size() < kBinaryKeypointBytes) return 0;
  write_header(p, PacketType::kKeypoints, 0, out.data());
  std::uint8_t* q = out.data() + kBinaryHeaderBytes;
  for (const auto& lm : p.keypoints)
    for (float v : lm) {
      store_le<float>(q, v);
      q += 4;
    }
  return kBinaryKeypointBytes;
}

std::size_t encode_session_binary(const Packet& p, std::span<std::uint8_t> out) noexcept {
  if (out.size() < kBinarySessionBytes) return 0;
  write_header(p, PacketType::kSession, 0, out.data());
  std::uint8_t* q = out.data() + kBinaryHeaderBytes;
  for (int k = 0; k < 9; ++k) {
    store_le<float>(q, p.camera_R_model(k / 3, k % 3));
    q += 4;
  }
  return kBinarySessionBytes;
}

std::string encode_imu_json(const Packet& p) {
  const bool inertial = p.imu.kind == ImuFrameKind::kInertial;
  std::string s = header_json("imu", p) + ",\"frame\":\"" + (inertial ? "inertial" : "camera") + "\",\"" +
                  (inertial ? "quat" : "R") + "\":[";
  for (int i = 0; i < body::kNumImus; ++i) {
    s += i ? "," : "";
    if (!p.imu.present[i]) {
      s += "null";
      continue;
    }
    s += "[";
    if (inertial) {
      append_floats(s, p.imu.raw.inertial_q_sensor[i].data(), 4);
    } else {
      append_floats(s, p.imu.camera_R_bone[i].data(), 9);  // row-major storage
    }
    s += "]";
  }
  s += "],\"acc\":[";
  for (int i = 0; i < body::kNumImus; ++i) {
    s += i ? "," : "";
    if (!p.imu.present[i]) {
      s += "null";
      continue;
    }
    s += "[";
    append_floats(s, inertial ? p.imu.raw.acc_inertial[i].data() : p.imu.acc_camera[i].data(), 3);
    s += "]";
  }
  return s + "]}";
}

std::string encode_keypoints_json(const Packet& p) {
  std::string s = header_json("keypoints", p) + ",\"space\":\"plane\",\"landmarks\":[";
  for (int n = 0; n < body::kNumLandmarks; ++n) {
    s += n ? ",[" : "[";
    append_floats(s, p.keypoints[n].data(), 3);
    s += "]";
  }
  return s + "]}";
}

std::string encode_session_json(const Packet& p) {
  std::string s = header_json("session", p) + ",\"camera_R_model\":[";
  append_floats(s, p.camera_R_model.data(), 9);
  return s + "]}";
}

std::string encode_authors_ascii(const Packet& p) {
  std::string s;
  for (int n = 0; n < body::kNumLandmarks; ++n) {
    if (n) s += ",";
    append_floats(s, p.keypoints[n].data(), 3);
  }
  s += "#";
  for (int i = 0; i < body::kNumImus; ++i) {
    if (i) s += ",";
    append_floats(s, p.imu.camera_R_bone[i].data(), 9);
  }
  s += "#";
  for (int i = 0; i < body::kNumImus; ++i) {
    if (i) s += ",";
    append_floats(s, p.imu.acc_camera[i].data(), 3);
  }
  s += "#";
  append_floats(s, p.camera_R_model.data(), 9);
  return s;
}

}  // namespace robustcap::live
