#include "robustcap/synth/shards.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>

#include "random.h"
#include "robustcap/base/error.h"
#include "robustcap/motion/resample.h"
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

struct ClipBatch {
  std::vector<Column> columns;
  std::vector<std::int32_t> lengths, start_frames, passes;
  std::vector<float> speeds;
  std::vector<bool> mirrored, imu_noise;
  std::vector<std::string> names, sequences, vision;
  int clips = 0;

  ClipBatch() {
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
    passes.clear();
    speeds.clear();
    mirrored.clear();
    imu_noise.clear();
    names.clear();
    sequences.clear();
    vision.clear();
    clips = 0;
  }
  // Appends clip `c` of `other` (frames_per_clip padded frames per clip in both).
  void append_clip(const ClipBatch& other, int c, int frames_per_clip) {
    for (std::size_t k = 0; k < columns.size(); ++k) {
      const Column& from = other.columns[k];
      const std::size_t width = from.width() * (from.per_frame ? static_cast<std::size_t>(frames_per_clip) : 1);
      const auto begin = from.values.begin() + static_cast<std::ptrdiff_t>(width * static_cast<std::size_t>(c));
      columns[k].values.insert(columns[k].values.end(), begin, begin + static_cast<std::ptrdiff_t>(width));
    }
    lengths.push_back(other.lengths[c]);
    start_frames.push_back(other.start_frames[c]);
    passes.push_back(other.passes[c]);
    speeds.push_back(other.speeds[c]);
    mirrored.push_back(other.mirrored[c]);
    imu_noise.push_back(other.imu_noise[c]);
    names.push_back(other.names[c]);
    sequences.push_back(other.sequences[c]);
    vision.push_back(other.vision[c]);
    ++clips;
  }
};

void ClipBatchDeleter::operator()(ClipBatch* batch) const noexcept { delete batch; }
int clip_count(const ClipBatch& batch) noexcept { return batch.clips; }

void AugmentOptions::validate() const {
  if (copies < 1) throw Error(ErrorKind::kValue, "AugmentOptions.copies: expected >= 1, got " + std::to_string(copies));
  if (!(speed_min > 0) || !(speed_max >= speed_min) || !std::isfinite(speed_max))
    throw Error(ErrorKind::kValue, "AugmentOptions: expected 0 < speed_min <= speed_max, got " +
                                       std::to_string(speed_min) + " and " + std::to_string(speed_max));
  if (!(vision_failure_share >= 0 && vision_failure_share <= 1))
    throw Error(ErrorKind::kValue, "AugmentOptions.vision_failure_share: expected a value in [0, 1], got " +
                                       std::to_string(vision_failure_share));
  imu.validate();
  vision.validate();
}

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
  augment.validate();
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
    : directory_(std::move(directory)), options_(options), pending_(new ClipBatch) {
  options_.validate();
  std::error_code ec;
  std::filesystem::create_directories(directory_, ec);
  if (ec || !std::filesystem::is_directory(directory_)) {
    throw Error(ErrorKind::kIo, directory_.string() + ": cannot create the shard folder (" + ec.message() + ")");
  }
}

ShardWriter::~ShardWriter() = default;

ClipBatchPtr make_clips(const body::BodyModel& model, const motion::Motion& motion, const ConfidenceBank* bank,
                        bool mirrored, int pass, double speed, const ShardOptions& options, bool augment,
                        std::mt19937_64& rng) {
  ClipBatchPtr batch(new ClipBatch);
  PosedSequence posed;
  pose_sequence(model, motion, posed);
  VirtualImus imus;
  synthesize_imus(posed, options.acceleration, imus);
  const AugmentOptions& aug = options.augment;
  const bool noisy_imus = augment && aug.imu_noise;
  if (noisy_imus) apply_imu_noise(aug.imu, posed.fps, rng, imus);
  SequenceLabels labels;
  sequence_labels(posed, options, labels);

  const int N = options.clip_frames;
  const int T = posed.frames;
  const Vec3f origin = T > 0 ? posed.joints[0] : Vec3f::Zero();  // spec §6.7 step 1: first-frame root
  std::vector<float> confidence(static_cast<std::size_t>(N) * kNumLandmarks);
  std::vector<Vec3f> p_camera(static_cast<std::size_t>(N) * kNumLandmarks), kp(static_cast<std::size_t>(N) * kNumLandmarks),
      kp_norm(kNumLandmarks);
  int added = 0;
  // Spec §7.1: drop the first and last frame, then consecutive non-overlapping clips.
  for (int start = 1; start < T - 1; start += N) {
    const int L = std::min(N, T - 1 - start);
    if (L < options.min_clip_frames) break;
    const std::span<const Vec3f> clip_joints(posed.joints.data() + static_cast<std::size_t>(start) * kNumJoints,
                                             static_cast<std::size_t>(L) * kNumJoints);
    const Camera camera = random_camera(options.camera, clip_joints, origin, rng);
    const Mat3f& R_cw = camera.camera_R_world;
    sample_confidences(options.confidence, bank, L, posed.fps, rng, confidence);
    const std::size_t clip_points = static_cast<std::size_t>(L) * kNumLandmarks;
    for (int f = 0; f < L; ++f) {
      const std::size_t t = static_cast<std::size_t>(start + f);
      const std::size_t at = static_cast<std::size_t>(f) * kNumLandmarks;
      for (int n = 0; n < kNumLandmarks; ++n) p_camera[at + n] = camera.to_camera(posed.landmarks[t * kNumLandmarks + n]);
      project_keypoints(std::span<const Vec3f>(p_camera.data() + at, kNumLandmarks),
                        std::span<const float>(confidence.data() + at, kNumLandmarks),
                        std::span<Vec3f>(kp.data() + at, kNumLandmarks));
    }
    add_keypoint_noise(options.keypoint_noise_scale, rng, std::span<Vec3f>(kp.data(), clip_points));
    // Detector failures on a share of the augmented clips, half of them light, half heavy.
    std::string vision = "none";
    if (augment && aug.vision_failure_share > 0 && detail::uniform01(rng) < aug.vision_failure_share) {
      vision = detail::uniform01(rng) < 0.5 ? "light" : "heavy";
      const auto episodes = preset_failure_episodes(vision, L, posed.fps, rng);
      apply_vision_failures(episodes, camera, aug.vision, posed.fps,
                            std::span<const Vec3f>(p_camera.data(), clip_points), rng,
                            std::span<Vec3f>(kp.data(), clip_points));
    }

    auto& c = batch->columns;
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
      // The root frame is the pelvis IMU's (spec §4.1), as the estimator sees it: with IMU errors
      // the labels of the root-frame networks are expressed in the measured frame too, so that the
      // estimator's R_CR maps them back correctly.
      const Mat3f root_R_world = imus.orientations[t * kNumImus + kNumImus - 1].transpose();
      for (int i = 0; i < kNumImus; ++i) {
        const Vec3f& a = imus.accelerations[t * kNumImus + i];
        const Mat3f& o = imus.orientations[t * kNumImus + i];
        put(c[kAccRoot].values, Vec3f(root_R_world * a));
        put(c[kOriRoot].values, i == kNumImus - 1 ? Mat3f(Mat3f::Identity()) : Mat3f(root_R_world * o));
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
      const Vec3f velocity_root = root_R_world * (G[0] * labels.root_velocity[t]);
      put(c[kVelocityRoot].values, velocity_root);
      put(c[kVelocityLabel].values, Vec3f(velocity_root / options.velocity_scale));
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
    batch->lengths.push_back(L);
    batch->start_frames.push_back(start);
    batch->passes.push_back(pass);
    batch->speeds.push_back(static_cast<float>(speed));
    batch->mirrored.push_back(mirrored);
    batch->imu_noise.push_back(noisy_imus);
    batch->vision.push_back(vision);
    batch->sequences.push_back(motion.source);
    batch->names.push_back(motion.source + "#" + std::to_string(pass) + (mirrored ? "m" : "") + "." + std::to_string(added));
    ++batch->clips;
    ++added;
  }
  return batch;
}

int ShardWriter::add_motion(const body::BodyModel& model, const motion::Motion& motion, const ConfidenceBank* bank,
                            bool mirrored, std::mt19937_64& rng) {
  ClipBatchPtr batch = make_clips(model, motion, bank, mirrored, 0, 1.0, options_, false, rng);
  add(*batch);
  return batch->clips;
}

void ShardWriter::add(ClipBatch& batch) {
  for (int c = 0; c < batch.clips; ++c) {
    pending_->append_clip(batch, c, options_.clip_frames);
    ++total_clips_;
    total_frames_ += batch.lengths[c];
    if (pending_->clips == options_.clips_per_shard) flush();
  }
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
  npz.set("pass", io::NpyArray::from_i32({C}, pending_->passes));
  npz.set("speed", io::NpyArray::from_f32({C}, pending_->speeds));
  // std::vector<bool> has no contiguous storage to span over.
  const auto bools = [&](const std::vector<bool>& v) {
    std::unique_ptr<bool[]> out(new bool[v.size()]);
    for (std::size_t i = 0; i < v.size(); ++i) out[i] = v[i];
    return io::NpyArray::from_bool({C}, std::span<const bool>(out.get(), v.size()));
  };
  npz.set("mirrored", bools(pending_->mirrored));
  npz.set("imu_noise", bools(pending_->imu_noise));
  npz.set("vision_failure", io::NpyArray::from_strings({C}, pending_->vision));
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

namespace {

// FNV-1a of the file name: a file's draws do not depend on which other files are in the build.
std::uint64_t name_seed(std::uint64_t seed, const std::string& name) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char ch : name) {
    h ^= ch;
    h *= 1099511628211ULL;
  }
  return seed ^ h;
}

// What a worker makes of one file.
struct FileResult {
  bool ok = false;
  std::string error;                   // when !ok
  std::string flavour;
  std::vector<std::string> warnings;
  std::int64_t source_frames = 0;      // at 60 fps
  std::vector<ClipBatchPtr> batches;   // in pass order, each unmirrored then mirrored
};

FileResult process_file(const std::filesystem::path& file,
                        const std::function<LoadedMotion(const std::filesystem::path&)>& load,
                        const body::BodyModel& model, const ConfidenceBank* bank, const ShardOptions& options) {
  FileResult r;
  try {
    LoadedMotion loaded = load(file);
    motion::Motion m = std::move(loaded.motion);
    if (std::abs(m.fps - options.expected_fps) > 1e-6) m = motion::resample(m, options.expected_fps);
    r.flavour = std::move(loaded.flavour);
    r.warnings = std::move(loaded.warnings);
    r.source_frames = m.frames();
    std::mt19937_64 rng(name_seed(options.seed, file.filename().string()));
    const AugmentOptions& aug = options.augment;
    for (int pass = 0; pass < aug.copies; ++pass) {
      double speed = 1.0;
      if (pass > 0 && aug.speed_max > aug.speed_min)
        speed = std::exp(detail::uniform(rng, std::log(aug.speed_min), std::log(aug.speed_max)));
      const motion::Motion warped = speed == 1.0 ? m : motion::change_speed(m, speed);
      r.batches.push_back(make_clips(model, warped, bank, false, pass, speed, options, pass > 0, rng));
      if (options.mirror)
        r.batches.push_back(make_clips(model, mirror_motion(warped), bank, true, pass, speed, options, pass > 0, rng));
    }
    r.ok = true;
  } catch (const Error& e) {
    r.ok = false;
    r.error = e.what();
    r.batches.clear();
  }
  return r;
}

}  // namespace

DatasetProgress build_dataset(std::span<const std::filesystem::path> files,
                              const std::function<LoadedMotion(const std::filesystem::path&)>& load,
                              const body::BodyModel& model, const ConfidenceBank* bank,
                              const std::filesystem::path& output_directory, const ShardOptions& options,
                              const DatasetCallbacks& callbacks, int threads) {
  options.validate();
  ShardWriter writer(output_directory, options);
  DatasetProgress progress;
  progress.files_total = static_cast<int>(files.size());
  const unsigned hardware = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t workers =
      std::max<std::size_t>(1, std::min<std::size_t>(threads > 0 ? static_cast<std::size_t>(threads) : hardware, files.size()));
  const std::size_t max_in_flight = 2 * workers;

  // Workers take files in order and park results; this thread writes them in file order.
  std::mutex mutex;
  std::condition_variable result_ready, slot_free;
  std::map<std::size_t, FileResult> results;
  std::size_t next_file = 0, next_to_write = 0;
  bool stop = false;
  const auto work = [&] {
    for (;;) {
      std::size_t index;
      {
        std::unique_lock<std::mutex> lock(mutex);
        slot_free.wait(lock, [&] { return stop || next_file >= files.size() || next_file < next_to_write + max_in_flight; });
        if (stop || next_file >= files.size()) return;
        index = next_file++;
      }
      FileResult r = process_file(files[index], load, model, bank, options);
      {
        std::lock_guard<std::mutex> lock(mutex);
        results.emplace(index, std::move(r));
      }
      result_ready.notify_all();
    }
  };
  std::vector<std::thread> pool;
  for (std::size_t t = 0; t < workers; ++t) pool.emplace_back(work);
  const auto join = [&] {
    {
      std::lock_guard<std::mutex> lock(mutex);
      stop = true;
    }
    slot_free.notify_all();
    for (auto& thread : pool) thread.join();
  };
  try {
    for (std::size_t i = 0; i < files.size(); ++i) {
      FileResult r;
      {
        std::unique_lock<std::mutex> lock(mutex);
        result_ready.wait(lock, [&] { return results.count(i) > 0; });
        r = std::move(results.at(i));
        results.erase(i);
        next_to_write = i + 1;
      }
      slot_free.notify_all();
      if (r.ok) {
        for (auto& batch : r.batches) writer.add(*batch);
        progress.source_frames += r.source_frames;
        auto it = std::find_if(progress.flavours.begin(), progress.flavours.end(),
                               [&](const auto& f) { return f.first == r.flavour; });
        if (it == progress.flavours.end()) progress.flavours.emplace_back(r.flavour, 1);
        else ++it->second;
        progress.warnings += static_cast<int>(r.warnings.size());
        if (callbacks.on_warning)
          for (const auto& w : r.warnings) callbacks.on_warning(files[i], w);
      } else {
        ++progress.skipped;
        if (callbacks.on_skip) callbacks.on_skip(files[i], r.error);
      }
      ++progress.files_done;
      progress.clips = writer.clips();
      progress.frames = writer.frames();
      if (callbacks.on_progress) callbacks.on_progress(progress);
    }
    progress.shards = writer.finish();
  } catch (...) {
    join();
    throw;
  }
  join();
  progress.clips = writer.clips();
  progress.frames = writer.frames();
  return progress;
}

}  // namespace robustcap::synth
