#include "robustcap/live/packets.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <string_view>
#include <vector>

#include <simdjson.h>

#include "robustcap/base/little_endian.h"
#include "robustcap/fusion/sensor_frame.h"

namespace robustcap::live {
namespace {

constexpr float kQuaternionTolerance = 1e-2f;

// The estimator's rotation check (fusion::check_sensor_frame), named by the packet's fields.
Status check_rotation(const Mat3f& R, int imu) noexcept {
  if (!R.allFinite()) return Status::failure(ErrorKind::kValue, "imu %d R: expected finite values, got a NaN or inf", imu);
  if (const fusion::RotationDeviation d = fusion::rotation_deviation(R); !d.within_tolerance())
    return Status::failure(ErrorKind::kValue,
                           "imu %d R: expected a rotation matrix (|R^T R - I| and |det - 1| <= %g), got %.3g, det %.3g", imu,
                           static_cast<double>(fusion::kRotationTolerance), static_cast<double>(d.orthogonality),
                           static_cast<double>(d.det));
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
//
// simdjson's On-Demand parser, one per thread with its padded copy of the input, both sized for
// 16 KB documents at the first JSON packet (the server's default packet limit) and grown to the next
// power of two by a larger one: after that first packet, parsing allocates nothing.
// One pass over the top-level object; fields may come in any order, unknown ones are skipped, and
// what a field holds is checked only where the packet's type and frame make it count.

namespace sj = simdjson::ondemand;

struct JsonScratch {
  sj::parser parser;
  std::vector<char> padded;
};

JsonScratch& json_scratch() {
  thread_local JsonScratch scratch;
  return scratch;
}

// Exactly n numbers in a JSON array.
bool read_numbers(sj::value v, float* out, std::size_t n) noexcept {
  sj::array a;
  if (v.get_array().get(a)) return false;
  std::size_t k = 0;
  for (auto element : a) {
    double d;
    if (k == n || element.get_double().get(d)) return false;
    out[k++] = static_cast<float>(d);
  }
  return k == n;
}

// A 3x3 given as [[3],[3],[3]] or as 9 numbers, into out[0..8] row-major.
bool read_matrix(sj::value v, float* out) noexcept {
  sj::array a;
  if (v.get_array().get(a)) return false;
  int rows = 0, flat = 0;
  for (auto element : a) {
    sj::value e;
    sj::json_type type;
    if (element.error() || element.get(e) || e.type().get(type)) return false;
    if (type == sj::json_type::array) {
      if (flat > 0 || rows == 3 || !read_numbers(e, out + 3 * rows, 3)) return false;
      ++rows;
    } else {
      double d;
      if (rows > 0 || flat == 9 || e.get_double().get(d)) return false;
      out[flat++] = static_cast<float>(d);
    }
  }
  return rows == 3 || flat == 9;
}

Mat3f to_matrix(const float (&v)[9]) noexcept {
  Mat3f R;
  for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = v[k];
  return R;
}

// One of the string-valued fields: absent, one of the expected words, or anything else.
enum class Word : std::uint8_t { kAbsent, kImu, kKeypoints, kSession, kCamera, kInertial, kPlane, kNormalized, kOther };

Word read_word(sj::value v) noexcept {
  std::string_view text;
  if (v.get_string().get(text)) return Word::kOther;
  if (text == "imu") return Word::kImu;
  if (text == "keypoints") return Word::kKeypoints;
  if (text == "session") return Word::kSession;
  if (text == "camera") return Word::kCamera;
  if (text == "inertial") return Word::kInertial;
  if (text == "plane") return Word::kPlane;
  if (text == "normalized") return Word::kNormalized;
  return Word::kOther;
}

// The six per-IMU entries of "R", "quat" or "acc": each null or `width` numbers (R: a 3x3).
struct ImuEntries {
  enum class Entry : std::uint8_t { kNull, kOk, kBad };
  bool seen = false;
  bool six = false;  // an array of exactly 6 entries
  std::array<Entry, body::kNumImus> entry{};
  std::array<std::array<float, 9>, body::kNumImus> values{};

  void read(sj::value v, int width) noexcept {
    seen = true;
    sj::array a;
    if (v.get_array().get(a)) return;
    int i = 0;
    for (auto element : a) {
      sj::value e;
      if (i == body::kNumImus || element.get(e)) return;
      bool is_null = false;
      if (e.is_null().get(is_null)) return;
      if (is_null) {
        entry[i] = Entry::kNull;
      } else {
        const bool ok = width == 9 ? read_matrix(e, values[i].data())
                                   : read_numbers(e, values[i].data(), static_cast<std::size_t>(width));
        entry[i] = ok ? Entry::kOk : Entry::kBad;
      }
      ++i;
    }
    six = i == body::kNumImus;
  }
};

struct JsonFields {
  Word type = Word::kAbsent;
  bool type_is_string = false;
  bool integers_ok = true;
  std::int64_t subject = 0, sequence = 0, t_ns = 0;
  Word frame = Word::kAbsent;
  ImuEntries R, quat, acc;
  bool landmarks_seen = false;
  int landmark_count = 0, first_bad_landmark = -1;
  Keypoints landmarks{};
  Word space = Word::kAbsent;
  bool K_seen = false, K_ok = false, size_seen = false, size_ok = false;
  float K[9] = {}, image_size[2] = {};
  bool camera_R_model_ok = false;
  float camera_R_model[9] = {};
};

// Reads every top-level field; false on invalid JSON (syntax, or a top level that is not one object).
bool read_fields(sj::document& doc, JsonFields& f) noexcept {
  sj::object obj;
  if (doc.get_object().get(obj)) return false;
  for (auto field : obj) {
    std::string_view key;
    sj::value v;
    if (field.error() || field.unescaped_key().get(key) || field.value().get(v)) return false;
    auto integer = [&](std::int64_t& out) {
      if (v.get_int64().get(out)) f.integers_ok = false;
    };
    if (key == "type") {
      std::string_view text;
      f.type_is_string = !v.get_string().get(text);
      f.type = f.type_is_string ? read_word(v) : Word::kOther;
    } else if (key == "subject") {
      integer(f.subject);
    } else if (key == "seq") {
      integer(f.sequence);
    } else if (key == "t_ns") {
      integer(f.t_ns);
    } else if (key == "frame") {
      f.frame = read_word(v);
    } else if (key == "R") {
      f.R.read(v, 9);
    } else if (key == "quat") {
      f.quat.read(v, 4);
    } else if (key == "acc") {
      f.acc.read(v, 3);
    } else if (key == "landmarks") {
      f.landmarks_seen = true;
      f.landmark_count = -1;
      sj::array a;
      if (v.get_array().get(a)) continue;
      f.landmark_count = 0;
      for (auto element : a) {
        sj::value e;
        if (element.get(e)) return false;
        const int n = f.landmark_count++;
        if (n < body::kNumLandmarks && !read_numbers(e, f.landmarks[n].data(), 3) && f.first_bad_landmark < 0)
          f.first_bad_landmark = n;
      }
    } else if (key == "space") {
      f.space = read_word(v);
    } else if (key == "K") {
      f.K_seen = true;
      f.K_ok = read_matrix(v, f.K);
    } else if (key == "image_size") {
      f.size_seen = true;
      f.size_ok = read_numbers(v, f.image_size, 2);
    } else if (key == "camera_R_model") {
      f.camera_R_model_ok = read_matrix(v, f.camera_R_model);
    }
  }
  // Nothing may follow the object: current_location() fails (OUT_OF_BOUNDS) only at the end.
  const char* rest = nullptr;
  return doc.current_location().get(rest) != simdjson::SUCCESS;
}

Status parse_json(std::span<const std::uint8_t> b, Packet& out) noexcept {
  JsonScratch& scratch = json_scratch();
  JsonFields f;
  if (scratch.parser.capacity() < b.size() || scratch.padded.size() < b.size() + simdjson::SIMDJSON_PADDING) {
    const std::size_t capacity = std::bit_ceil(std::max<std::size_t>(b.size(), 16384));
    try {  // only growing the scratch can throw (std::bad_alloc)
      scratch.padded.resize(capacity + simdjson::SIMDJSON_PADDING);
    } catch (...) {
      return Status::failure(ErrorKind::kFormat, "JSON packet: could not be parsed (out of memory)");
    }
    if (scratch.parser.allocate(capacity) != simdjson::SUCCESS)
      return Status::failure(ErrorKind::kFormat, "JSON packet: could not be parsed (out of memory)");
  }
  std::memcpy(scratch.padded.data(), b.data(), b.size());
  sj::document doc;
  if (scratch.parser.iterate(scratch.padded.data(), b.size(), scratch.padded.size()).get(doc) || !read_fields(doc, f))
    return Status::failure(ErrorKind::kFormat, "JSON packet: expected an object (one complete JSON document)");
  if (!f.type_is_string) return Status::failure(ErrorKind::kFormat, "JSON packet: expected a \"type\" string");
  if (!f.integers_ok) return Status::failure(ErrorKind::kFormat, "JSON packet: subject, seq and t_ns must be integers");
  if (f.subject < 0 || f.subject > 65535) return Status::failure(ErrorKind::kValue, "JSON packet: subject: expected 0..65535");
  if (f.type == Word::kImu) {
    if (f.frame != Word::kAbsent && f.frame != Word::kCamera && f.frame != Word::kInertial)
      return Status::failure(ErrorKind::kFormat, "JSON IMU packet: frame: expected \"camera\" or \"inertial\"");
    const bool inertial = f.frame == Word::kInertial;
    const ImuEntries& rot = inertial ? f.quat : f.R;
    if (!rot.six || !f.acc.six)
      return Status::failure(ErrorKind::kFormat, "JSON IMU packet: expected \"%s\" and \"acc\" with 6 entries each",
                             inertial ? "quat" : "R");
    ImuPacket& imu = out.imu;
    imu.kind = inertial ? ImuFrameKind::kInertial : ImuFrameKind::kCamera;
    for (int i = 0; i < body::kNumImus; ++i) {
      imu.present[i] = rot.entry[i] != ImuEntries::Entry::kNull;
      imu.raw.present[i] = imu.present[i];
      if (!imu.present[i]) continue;
      if (rot.entry[i] != ImuEntries::Entry::kOk || f.acc.entry[i] != ImuEntries::Entry::kOk)
        return Status::failure(ErrorKind::kFormat, "JSON IMU packet: imu %d: expected %s and 3 numbers", i,
                               inertial ? "4 numbers (w,x,y,z)" : "a 3x3 matrix");
      const float* r = rot.values[i].data();
      const float* a = f.acc.values[i].data();
      if (inertial) {
        imu.raw.inertial_q_sensor[i] = Vec4f(r[0], r[1], r[2], r[3]);
        imu.raw.acc_inertial[i] = Vec3f(a[0], a[1], a[2]);
      } else {
        for (int k = 0; k < 9; ++k) imu.camera_R_bone[i](k / 3, k % 3) = r[k];
        imu.acc_camera[i] = Vec3f(a[0], a[1], a[2]);
      }
    }
    if (Status s = check_imu(imu); !s) return s;
    out.type = PacketType::kImu;
  } else if (f.type == Word::kKeypoints) {
    if (!f.landmarks_seen || f.landmark_count != body::kNumLandmarks)
      return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: expected \"landmarks\" with 33 entries");
    if (f.first_bad_landmark >= 0)
      return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: landmark %d: expected 3 numbers", f.first_bad_landmark);
    out.keypoints = f.landmarks;
    if (f.space == Word::kNormalized) {
      if (!f.K_seen || !f.size_seen || !f.K_ok || !f.size_ok)
        return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: space \"normalized\" needs \"K\" (3x3) and \"image_size\" [w,h]");
      const Mat3f K = to_matrix(f.K);
      const float* size = f.image_size;
      if (!K.allFinite() || !(K(0, 0) > 0) || !(K(1, 1) > 0) || !(size[0] > 0) || !(size[1] > 0) || !std::isfinite(size[0]) ||
          !std::isfinite(size[1]))
        return Status::failure(ErrorKind::kValue, "JSON keypoint packet: K and image_size: expected positive focal lengths and size");
      out.has_camera_K = true;
      out.camera_K = K;
      out.image_size_px = {size[0], size[1]};
      // Image-normalised -> pixels -> z = 1 plane (spec §10.5: (x, y) := K^-1 (u, v, 1)).
      for (auto& lm : out.keypoints) {
        const float u = lm[0] * size[0], v = lm[1] * size[1];
        const float y = (v - K(1, 2)) / K(1, 1);
        const float x = (u - K(0, 2) - K(0, 1) * y) / K(0, 0);
        lm[0] = x;
        lm[1] = y;
      }
    } else if (f.space != Word::kAbsent && f.space != Word::kPlane) {
      return Status::failure(ErrorKind::kFormat, "JSON keypoint packet: space: expected \"plane\" or \"normalized\"");
    }
    if (Status s = check_keypoints(out.keypoints); !s) return s;
    out.type = PacketType::kKeypoints;
  } else if (f.type == Word::kSession) {
    if (!f.camera_R_model_ok)
      return Status::failure(ErrorKind::kFormat, "JSON session packet: expected \"camera_R_model\" (3x3)");
    out.camera_R_model = to_matrix(f.camera_R_model);
    if (Status s = check_session(out.camera_R_model); !s) return s;
    out.type = PacketType::kSession;
  } else {
    return Status::failure(ErrorKind::kFormat, "JSON packet: type: expected \"imu\", \"keypoints\" or \"session\"");
  }
  out.subject = static_cast<std::uint16_t>(f.subject);
  out.sequence = static_cast<std::uint32_t>(f.sequence);
  out.t_ns = f.t_ns;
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
  out.has_camera_K = false;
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
