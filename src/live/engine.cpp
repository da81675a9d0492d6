#include "robustcap/live/engine.h"

#include <cstring>

#include "robustcap/base/error.h"
#include "robustcap/base/little_endian.h"
#include "robustcap/math/filled.h"

namespace robustcap::live {
namespace {

// The pose frame's fields in order, little-endian (base/little_endian.h).
template <typename T> void put(std::uint8_t*& p, T v) noexcept {
  store_le(p, v);
  p += sizeof(T);
}
template <typename T> T get(const std::uint8_t*& p) noexcept {
  const T v = load_le<T>(p);
  p += sizeof(T);
  return v;
}

}  // namespace

void EngineOptions::validate() const {
  if (max_subjects < 1 || max_subjects > 64)
    throw Error(ErrorKind::kValue, "EngineOptions.max_subjects: expected 1..64, got " + std::to_string(max_subjects));
  estimator.validate();
}

void serialize_pose_frame(const PoseFrame& f, std::span<std::uint8_t, kPoseFrameBytes> out) noexcept {
  std::uint8_t* p = out.data();
  put(p, f.subject);
  put(p, f.sequence);
  put(p, f.t_ns);
  put(p, f.frame);
  for (const Mat3f& R : f.local_rotations)
    for (int k = 0; k < 9; ++k) put(p, R(k / 3, k % 3));
  for (int d = 0; d < 3; ++d) put(p, f.p_camera_root[d]);
  put(p, f.confidence);
  put(p, f.contact[0]);
  put(p, f.contact[1]);
  for (int k = 0; k < 9; ++k) put(p, f.camera_R_model(k / 3, k % 3));
}

void deserialize_pose_frame(std::span<const std::uint8_t, kPoseFrameBytes> in, PoseFrame& f) noexcept {
  const std::uint8_t* p = in.data();
  f.subject = get<std::uint16_t>(p);
  f.sequence = get<std::uint32_t>(p);
  f.t_ns = get<std::int64_t>(p);
  f.frame = get<std::uint64_t>(p);
  for (Mat3f& R : f.local_rotations)
    for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = get<float>(p);
  for (int d = 0; d < 3; ++d) f.p_camera_root[d] = get<float>(p);
  f.confidence = get<float>(p);
  f.contact[0] = get<float>(p);
  f.contact[1] = get<float>(p);
  for (int k = 0; k < 9; ++k) f.camera_R_model(k / 3, k % 3) = get<float>(p);
}

struct LiveEngine::Subject {
  fusion::Estimator estimator;
  fusion::SensorFrame frame;          // the newest keypoints live in frame.kp2d between IMU frames
  fusion::FrameOptions frame_options;
  fusion::Estimate estimate;
  std::array<bool, body::kNumImus> seen{};  // an IMU reading has arrived (absent ones are held)
  std::array<Mat3f, body::kNumImus> scratch_R = math::identity_matrices<body::kNumImus>();
  std::array<Vec3f, body::kNumImus> scratch_acc = math::zero_vectors<body::kNumImus>();
  Mat3f camera_R_model = Mat3f::Identity();
  std::optional<Mat3f> session_camera_R_model;
  std::uint64_t frames = 0;
  Subject(const fusion::MethodWeights& w, const body::BodyModel& b, const fusion::EstimatorOptions& o)
      : estimator(w, b, o) {
    clear_inputs();
  }
  // No camera frame yet: confidence 0 (IMU-only), like the authors' "no detection" keypoints
  // (spec §10.5), but on a fixed grid instead of random values so that a replay is bit-exact; the
  // points must not coincide because a first frame runs the visual branch whatever the confidence.
  void clear_inputs() noexcept {
    for (int n = 0; n < body::kNumLandmarks; ++n)
      frame.kp2d[n] = {static_cast<float>(n % 6) / 5.0f - 0.5f, static_cast<float>(n / 6) / 5.0f - 0.5f, 0.0f};
    for (auto& R : frame.camera_R_bone) R = Mat3f::Identity();
    for (auto& a : frame.acc_camera) a.setZero();
    seen = {};
  }
};

LiveEngine::LiveEngine(const fusion::MethodWeights& weights, const body::BodyModel& body,
                       std::optional<Calibration> calibration, EngineOptions options)
    : weights_(&weights), body_(&body), calibration_(std::move(calibration)), options_(std::move(options)) {
  options_.validate();
  subjects_.reserve(options_.max_subjects);
  for (int s = 0; s < options_.max_subjects; ++s) {
    auto subject = std::make_unique<Subject>(weights, body, options_.estimator);
    if (calibration_) {
      subject->camera_R_model = calibration_->camera_R_model();
      subject->estimator.set_gravity(calibration_->gravity_camera());
    }
    subjects_.push_back(std::move(subject));
  }
}

LiveEngine::~LiveEngine() = default;
LiveEngine::LiveEngine(LiveEngine&&) noexcept = default;
LiveEngine& LiveEngine::operator=(LiveEngine&&) noexcept = default;

std::uint64_t LiveEngine::frames(int subject) const noexcept {
  return subject >= 0 && subject < static_cast<int>(subjects_.size()) ? subjects_[subject]->frames : 0;
}

const fusion::SensorFrame& LiveEngine::sensor_frame(int subject) const noexcept { return subjects_[subject]->frame; }

const std::optional<Mat3f>& LiveEngine::session_camera_R_model(int subject) const noexcept {
  return subjects_[subject]->session_camera_R_model;
}

void LiveEngine::restart_subjects() {
  for (auto& s : subjects_) {
    // A new estimator, not reset(): reset keeps the live-mode counter and cache (as the original).
    s->estimator = fusion::Estimator(*weights_, *body_, options_.estimator);
    if (calibration_) s->estimator.set_gravity(calibration_->gravity_camera());
    if (s->session_camera_R_model) s->estimator.set_gravity(*s->session_camera_R_model * Vec3f(0.0f, -1.0f, 0.0f));
    s->clear_inputs();
    s->frames = 0;
  }
}

Vec3f LiveEngine::camera_gravity(int subject) const noexcept {
  return subject >= 0 && subject < static_cast<int>(subjects_.size()) ? subjects_[subject]->estimator.gravity()
                                                                      : Vec3f(0.0f, 1.0f, 0.0f);
}

Status LiveEngine::handle(const Packet& packet, PoseFrame& out, HandleResult& result) noexcept {
  if (packet.subject >= subjects_.size())
    return Status::failure(ErrorKind::kValue, "subject %u: expected 0..%d (serve --max-subjects)", packet.subject,
                           options_.max_subjects - 1);
  Subject& s = *subjects_[packet.subject];
  result = HandleResult::kAbsorbed;
  switch (packet.type) {
    case PacketType::kKeypoints:
      s.frame.kp2d = packet.keypoints;
      return {};
    case PacketType::kSession:
      s.camera_R_model = packet.camera_R_model;
      s.session_camera_R_model = packet.camera_R_model;
      s.estimator.set_gravity(packet.camera_R_model * Vec3f(0.0f, -1.0f, 0.0f));
      return {};
    case PacketType::kAuthorsFrame:
      // The authors' server reads R_CM (and gravity) from the first datagram and drops its frame.
      if (!authors_first_seen_) {
        authors_first_seen_ = true;
        s.camera_R_model = packet.camera_R_model;
        s.session_camera_R_model = packet.camera_R_model;
        s.estimator.set_gravity(packet.camera_R_model * Vec3f(0.0f, -1.0f, 0.0f));
        return {};
      }
      break;
    case PacketType::kImu:
      break;
  }
  // An IMU frame: map it to the camera frame into scratch, holding absent IMUs.
  const ImuPacket& imu = packet.imu;
  for (int i = 0; i < body::kNumImus; ++i)
    if (!imu.present[i] && !s.seen[i])
      return Status::failure(ErrorKind::kMissing, "subject %u: imu %d (%s) has sent no reading yet", packet.subject, i,
                             body::imu_name(i).data());
  if (imu.kind == ImuFrameKind::kInertial) {
    if (!calibration_)
      return Status::failure(ErrorKind::kUsage, "inertial IMU packet but no calibration loaded (serve --calibration)");
    RawImuFrame raw = imu.raw;
    for (int i = 0; i < body::kNumImus; ++i)
      if (!raw.present[i]) {  // a held IMU: any valid reading, replaced below
        raw.inertial_q_sensor[i] = Vec4f(1, 0, 0, 0);
        raw.acc_inertial[i].setZero();
        raw.present[i] = true;
      }
    if (Status st = calibration_->apply(raw, s.scratch_R, s.scratch_acc); !st) return st;
  } else {
    s.scratch_R = imu.camera_R_bone;
    s.scratch_acc = imu.acc_camera;
  }
  fusion::SensorFrame& f = s.frame;
  const auto previous_R = f.camera_R_bone;
  const auto previous_acc = f.acc_camera;
  for (int i = 0; i < body::kNumImus; ++i)
    if (imu.present[i]) {
      f.camera_R_bone[i] = s.scratch_R[i];
      f.acc_camera[i] = s.scratch_acc[i];
    }
  if (packet.type == PacketType::kAuthorsFrame) f.kp2d = packet.keypoints;
  s.frame_options.first_frame = s.frames == 0;
  s.frame_options.first_tran.reset();
  const Status st = s.estimator.step(f, s.frame_options, s.estimate);
  if (!st) {
    f.camera_R_bone = previous_R;  // a rejected frame leaves the held readings as they were
    f.acc_camera = previous_acc;
    return st;
  }
  for (int i = 0; i < body::kNumImus; ++i) s.seen[i] = s.seen[i] || imu.present[i];
  out.subject = packet.subject;
  out.sequence = packet.sequence;
  out.t_ns = packet.t_ns;
  out.frame = s.frames++;
  out.local_rotations = s.estimate.local_rotations;
  out.p_camera_root = s.estimate.p_camera_root;
  out.confidence = static_cast<float>(s.estimate.confidence);
  out.contact = s.estimate.contact;
  out.camera_R_model = s.camera_R_model;
  result = HandleResult::kPose;
  return {};
}

}  // namespace robustcap::live
