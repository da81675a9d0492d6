#include "robustcap/synth/shards.h"

#include <cmath>
#include <cstdio>
#include <string>
#include <system_error>

#include "robustcap/base/error.h"
#include "robustcap/synth/keypoints.h"
#include "robustcap/synth/mirror.h"

namespace robustcap::synth {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;

namespace {

constexpr int kLeftFootJoint = body::index(body::Joint::kLeftFoot);
constexpr int kRightFootJoint = body::index(body::Joint::kRightFoot);

// One array of the shard: per clip `dims` floats per frame (padded to clip_frames), or per clip only.
struct Column {
  Column(std::string name_, std::vector<std::int64_t> dims_, bool per_frame_ = true)
      : name(std::move(name_)), dims(std::move(dims_)), per_frame(per_frame_) {}
  std::string name;
  std::vector<std::int64_t> dims;
  bool per_frame = true;
  std::vector<float> values;
  std::size_t width() const {
    std::size_t w = 1;
    for (auto d : dims) w *= static_cast<std::size_t>(d);
    return w;
  }
};

enum ColumnId : std::size_t {
  kAccRoot, kOriRoot, kJointsRoot, kVelocityRoot, kVelocityLabel, kContact, kRotationsR6d,
  kAccCamera, kOriCamera, kKp2dRaw, kKp2dNormalised, kJointsCamera, kRootCamera,
  kCamRcw, kCamTcw, kCamK, kGravity, kNumColumns,
};

void put(std::vector<float>& v, const Vec3f& x) { v.insert(v.end(), {x.x(), x.y(), x.z()}); }
void put(std::vector<float>& v, const Mat3f& m) { v.insert(v.end(), m.data(), m.data() + 9); }

}  // namespace

struct ShardWriter::Pending {
  std::vector<Column> columns;
  std::vector<std::int32_t> lengths, start_frames;
  std::vector<bool> mirrored;
  std::vector<std::string> names, sequences;
  int clips = 0;

  Pending() {
    columns = {
        {"acc_root", {kNumImus, 3}},          {"ori_root", {kNumImus, 3, 3}},
        {"joints_root", {kNumJoints - 1, 3}}, {"velocity_root", {3}},
        {"velocity_label", {3}},              {"contact", {2}},
        {"rotations_r6d", {kNumJoints, 6}},   {"acc_camera", {kNumImus, 3}},
        {"ori_camera", {kNumImus, 3, 3}},     {"kp2d_raw", {kNumLandmarks, 3}},
        {"kp2d_normalised", {kNumLandmarks, 3}}, {"joints_camera", {kNumJoints - 1, 3}},
        {"root_camera", {3}},                 {"cam_R_cw", {3, 3}, false},
        {"cam_t_cw", {3}, false},             {"cam_K", {3, 3}, false},
        {"gravity", {3}, false},
    };
  }
  void clear() {
    for (Column& c : columns) c.values.clear();
    lengths.clear();
    start_frames.clear();
    mirrored.clear();
    names.clear();
    sequences.clear();
    clips = 0;
  }
};

void ShardOptions::validate() const {
  const auto positive = [](const char* field, double v) {
    if (!(v > 0) || !std::isfinite(v)) {
      throw Error(ErrorKind::kValue, std::string("ShardOptions.") + field + ": expected > 0, got " + std::to_string(v));
    }
  };
  if (clip_frames < 1) throw Error(ErrorKind::kValue, "ShardOptions.clip_frames: expected >= 1, got " + std::to_string(clip_frames));
  if (clips_per_shard < 1) {
    throw Error(ErrorKind::kValue, "ShardOptions.clips_per_shard: expected >= 1, got " + std::to_string(clips_per_shard));
  }
  if (min_clip_frames < 1 || min_clip_frames > clip_frames) {
    throw Error(ErrorKind::kValue, "ShardOptions.min_clip_frames: expected 1.." + std::to_string(clip_frames) +
                                       ", got " + std::to_string(min_clip_frames));
  }
  positive("contact_speed_mps", contact_speed_mps);
  positive("velocity_scale", velocity_scale);
  positive("expected_fps", expected_fps);
  if (!(keypoint_noise_scale >= 0.0f)) {
    throw Error(ErrorKind::kValue, "ShardOptions.keypoint_noise_scale: expected >= 0, got " +
                                       std::to_string(keypoint_noise_scale));
  }
  acceleration.validate();
  camera.validate();
  confidence.validate();
}

void sequence_labels(const PosedSequence& posed, const ShardOptions& options, SequenceLabels& out) {
  const int T = posed.frames;
  out.root_velocity.assign(static_cast<std::size_t>(T), Vec3f::Zero());
  out.contact.assign(static_cast<std::size_t>(T) * 2, 0.0f);
  const float half_fps = static_cast<float>(posed.fps * 0.5);
  const auto joint = [&](int t, int j) -> const Vec3f& { return posed.joints[static_cast<std::size_t>(t) * kNumJoints + j]; };
  for (int t = 1; t + 1 < T; ++t) {
    const Vec3f v_world = (joint(t + 1, 0) - joint(t - 1, 0)) * half_fps;
    out.root_velocity[t] = posed.global_rotations[static_cast<std::size_t>(t) * kNumJoints].transpose() * v_world;
    const int feet[2] = {kLeftFootJoint, kRightFootJoint};
    for (int k = 0; k < 2; ++k) {
      const float speed = (joint(t + 1, feet[k]) - joint(t - 1, feet[k])).norm() * half_fps;
      out.contact[static_cast<std::size_t>(t) * 2 + k] = speed < options.contact_speed_mps ? 1.0f : 0.0f;
    }
  }
  if (T >= 3) {
    for (int k = 0; k < 2; ++k) {
      out.contact[k] = out.contact[2 + k];
      out.contact[static_cast<std::size_t>(T - 1) * 2 + k] = out.contact[static_cast<std::size_t>(T - 2) * 2 + k];
    }
  }
}

ShardWriter::ShardWriter(std::filesystem::path directory, const ShardOptions& options)
    : directory_(std::move(directory)), options_(options), pending_(std::make_unique<Pending>()) {
  options_.validate();
  std::error_code ec;
  std::filesystem::create_directories(directory_, ec);
  if (ec || !std::filesystem::is_directory(directory_)) {
    throw Error(ErrorKind::kIo, directory_.string() + ": cannot create the shard folder (" + ec.message() + ")");
  }
}

ShardWriter::~ShardWriter() = default;

int ShardWriter::add_motion(const body::BodyModel& model, const motion::Motion& motion, const ConfidenceBank* bank,
                            bool mirrored, std::mt19937_64& rng) {
  PosedSequence posed;
  pose_sequence(model, motion, posed);
  VirtualImus imus;
  synthesize_imus(posed, options_.acceleration, imus);
  SequenceLabels labels;
  sequence_labels(posed, options_, labels);

  const int N = options_.clip_frames;
  const int T = posed.frames;
  const Vec3f origin = T > 0 ? posed.joints[0] : Vec3f::Zero();  // spec §6.7 step 1: first-frame root
  std::vector<float> confidence(static_cast<std::size_t>(N) * kNumLandmarks);
  std::vector<Vec3f> p_camera(kNumLandmarks), kp(static_cast<std::size_t>(N) * kNumLandmarks), kp_norm(kNumLandmarks);
  int added = 0;
  // Spec §7.1: drop the first and last frame, then consecutive non-overlapping clips.
  for (int start = 1; start < T - 1; start += N) {
    const int L = std::min(N, T - 1 - start);
    if (L < options_.min_clip_frames) break;
    const std::span<const Vec3f> clip_joints(posed.joints.data() + static_cast<std::size_t>(start) * kNumJoints,
                                             static_cast<std::size_t>(L) * kNumJoints);
    const Camera camera = random_camera(options_.camera, clip_joints, origin, rng);
    const Mat3f& R_cw = camera.camera_R_world;
    sample_confidences(options_.confidence, bank, L, posed.fps, rng, confidence);
    for (int f = 0; f < L; ++f) {
      const std::size_t t = static_cast<std::size_t>(start + f);
      for (int n = 0; n < kNumLandmarks; ++n) p_camera[n] = camera.to_camera(posed.landmarks[t * kNumLandmarks + n]);
      project_keypoints(p_camera, std::span<const float>(confidence.data() + static_cast<std::size_t>(f) * kNumLandmarks, kNumLandmarks),
                        std::span<Vec3f>(kp.data() + static_cast<std::size_t>(f) * kNumLandmarks, kNumLandmarks));
    }
    add_keypoint_noise(options_.keypoint_noise_scale, rng,
                       std::span<Vec3f>(kp.data(), static_cast<std::size_t>(L) * kNumLandmarks));

    auto& c = pending_->columns;
    for (int f = 0; f < N; ++f) {
      if (f >= L) {  // padding
        for (Column& col : c) {
          if (col.per_frame) col.values.insert(col.values.end(), col.width(), 0.0f);
        }
        continue;
      }
      const std::size_t t = static_cast<std::size_t>(start + f);
      const Mat3f* G = posed.global_rotations.data() + t * kNumJoints;
      const Vec3f* J = posed.joints.data() + t * kNumJoints;
      const Mat3f root_R_world = G[0].transpose();
      for (int i = 0; i < kNumImus; ++i) {
        const Vec3f& a = imus.accelerations[t * kNumImus + i];
        const Mat3f& o = imus.orientations[t * kNumImus + i];
        put(c[kAccRoot].values, Vec3f(root_R_world * a));
        put(c[kOriRoot].values, Mat3f(root_R_world * o));
        put(c[kAccCamera].values, Vec3f(R_cw * a));
        put(c[kOriCamera].values, Mat3f(R_cw * o));
      }
      for (int j = 1; j < kNumJoints; ++j) {
        put(c[kJointsRoot].values, Vec3f(root_R_world * (J[j] - J[0])));
        put(c[kJointsCamera].values, Vec3f(R_cw * (J[j] - J[0])));
      }
      for (int j = 0; j < kNumJoints; ++j) {
        const math::Vec6f r6d = math::matrix_to_r6d<float>(Mat3f(root_R_world * G[j]));
        c[kRotationsR6d].values.insert(c[kRotationsR6d].values.end(), r6d.data(), r6d.data() + 6);
      }
      put(c[kVelocityRoot].values, labels.root_velocity[t]);
      put(c[kVelocityLabel].values, Vec3f(labels.root_velocity[t] / options_.velocity_scale));
      c[kContact].values.insert(c[kContact].values.end(), {labels.contact[t * 2], labels.contact[t * 2 + 1]});
      put(c[kRootCamera].values, camera.to_camera(J[0]));
      const std::span<const Vec3f> raw(kp.data() + static_cast<std::size_t>(f) * kNumLandmarks, kNumLandmarks);
      normalize_keypoints(raw, kp_norm);
      for (int n = 0; n < kNumLandmarks; ++n) {
        put(c[kKp2dRaw].values, raw[n]);
        put(c[kKp2dNormalised].values, kp_norm[n]);
      }
    }
    put(c[kCamRcw].values, R_cw);
    put(c[kCamTcw].values, camera.camera_t_world);
    put(c[kCamK].values, camera.K);
    put(c[kGravity].values, camera.gravity_camera());
    pending_->lengths.push_back(L);
    pending_->start_frames.push_back(start);
    pending_->mirrored.push_back(mirrored);
    pending_->sequences.push_back(motion.source);
    pending_->names.push_back(motion.source + "#" + std::to_string(added));
    ++pending_->clips;
    ++added;
    ++total_clips_;
    if (pending_->clips == options_.clips_per_shard) flush();
  }
  return added;
}

void ShardWriter::flush() {
  if (pending_->clips == 0) return;
  const std::int64_t C = pending_->clips;
  io::NpzFile npz("shard");
  for (const Column& col : pending_->columns) {
    std::vector<std::int64_t> shape = {C};
    if (col.per_frame) shape.push_back(options_.clip_frames);
    shape.insert(shape.end(), col.dims.begin(), col.dims.end());
    npz.set(col.name, io::NpyArray::from_f32(shape, col.values));
  }
  npz.set("lengths", io::NpyArray::from_i32({C}, pending_->lengths));
  npz.set("start_frame", io::NpyArray::from_i32({C}, pending_->start_frames));
  // std::vector<bool> has no contiguous storage to span over.
  const std::size_t count = pending_->mirrored.size();
  std::unique_ptr<bool[]> mirrored(new bool[count]);
  for (std::size_t i = 0; i < count; ++i) mirrored[i] = pending_->mirrored[i];
  npz.set("mirrored", io::NpyArray::from_bool({C}, std::span<const bool>(mirrored.get(), count)));
  npz.set("name", io::NpyArray::from_strings({C}, pending_->names));
  npz.set("sequence", io::NpyArray::from_strings({C}, pending_->sequences));
  npz.set("fps", io::NpyArray::scalar_f64(options_.expected_fps));
  npz.set("velocity_scale", io::NpyArray::scalar_f64(options_.velocity_scale));
  char name[32];
  std::snprintf(name, sizeof name, "shard_%05d.npz", shards_written_);
  io::write_npz(directory_ / name, npz);
  ++shards_written_;
  pending_->clear();
}

int ShardWriter::finish() {
  flush();
  return shards_written_;
}

DatasetProgress build_dataset(std::span<const std::filesystem::path> files,
                              const std::function<motion::Motion(const std::filesystem::path&)>& load,
                              const body::BodyModel& model, const ConfidenceBank* bank,
                              const std::filesystem::path& output_directory, const ShardOptions& options,
                              const std::function<void(const DatasetProgress&)>& on_progress,
                              const std::function<void(const std::filesystem::path&, const std::string&)>& on_skip) {
  ShardWriter writer(output_directory, options);
  std::mt19937_64 rng(options.seed);
  DatasetProgress progress;
  progress.files_total = static_cast<int>(files.size());
  for (const auto& file : files) {
    try {
      const motion::Motion motion = load(file);
      if (std::abs(motion.fps - options.expected_fps) > 1.5) {
        throw Error(ErrorKind::kUnsupported, file.string() + ": expected " + std::to_string(options.expected_fps) +
                                                 " fps, got " + std::to_string(motion.fps) + " (resample first)");
      }
      writer.add_motion(model, motion, bank, false, rng);
      if (options.mirror) writer.add_motion(model, mirror_motion(motion), bank, true, rng);
    } catch (const Error& e) {
      ++progress.skipped;
      if (on_skip) on_skip(file, e.what());
    }
    ++progress.files_done;
    progress.clips = writer.clips();
    if (on_progress) on_progress(progress);
  }
  writer.finish();
  progress.clips = writer.clips();
  return progress;
}

}  // namespace robustcap::synth
