#include "robustcap/synth/sensor_synthesis.h"

#include <cmath>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/synth/keypoints.h"

namespace robustcap::synth {

using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;

void SensorSynthesisOptions::validate() const {
  acceleration.validate();
  confidence.validate();
  vision.validate();
  if (!(keypoint_noise_scale >= 0.0f) || !std::isfinite(keypoint_noise_scale)) {
    throw Error(ErrorKind::kValue, "SensorSynthesisOptions.keypoint_noise_scale: expected >= 0, got " +
                                       std::to_string(keypoint_noise_scale));
  }
}

void local_rotations_to_camera(const Camera& camera, std::span<const Mat3f> local_world, std::span<Mat3f> local_camera) {
  for (std::size_t i = 0; i < local_world.size(); ++i) {
    // Only joint 0 is relative to the world; the others are relative to their parents.
    local_camera[i] = i % kNumJoints == 0 ? Mat3f(camera.camera_R_world * local_world[i]) : local_world[i];
  }
}

void synthesize_sensors(const body::BodyModel& model, const motion::Motion& motion, const Camera& camera,
                        std::span<const FailureEpisode> episodes, const ConfidenceBank* bank,
                        const SensorSynthesisOptions& options, std::mt19937_64& rng, SensorSequence& out) {
  options.validate();
  camera.validate();
  if (!(motion.fps > 0.0) || !std::isfinite(motion.fps)) {
    throw Error(ErrorKind::kValue, motion.source + ": fps: expected > 0, got " + std::to_string(motion.fps));
  }
  check_episodes_fit(episodes, motion.frames());

  PosedSequence posed;
  pose_sequence(model, motion, posed);
  VirtualImus imus;
  synthesize_imus(posed, options.acceleration, imus);

  const int frames = posed.frames;
  const Mat3f& R = camera.camera_R_world;
  out.frames = frames;
  out.fps = motion.fps;
  out.camera = camera;
  out.episodes.assign(episodes.begin(), episodes.end());
  out.gravity = camera.gravity_camera();
  out.imu_ori.resize(imus.orientations.size());
  out.imu_acc.resize(imus.accelerations.size());
  for (std::size_t i = 0; i < imus.orientations.size(); ++i) {
    out.imu_ori[i] = R * imus.orientations[i];
    out.imu_acc[i] = R * imus.accelerations[i];
  }
  out.gt_pose.resize(motion.local_rotations.size());
  local_rotations_to_camera(camera, motion.local_rotations, out.gt_pose);
  out.gt_tran.resize(static_cast<std::size_t>(frames));
  for (int t = 0; t < frames; ++t) out.gt_tran[t] = camera.to_camera(motion.root_positions[t]);
  out.first_tran.reset();
  if (options.write_first_tran && frames > 0) out.first_tran = out.gt_tran[0];

  // 2D: clean confidences, true projections, then failures, then Eq. 2 noise with the final
  // confidences (a landmark the detector is unsure of is also placed less precisely).
  const std::size_t n_landmarks = static_cast<std::size_t>(frames) * kNumLandmarks;
  std::vector<float> confidence(n_landmarks);
  sample_confidences(options.confidence, bank, frames, motion.fps, rng, confidence);
  std::vector<Vec3f> p_camera(n_landmarks);
  for (std::size_t i = 0; i < n_landmarks; ++i) p_camera[i] = camera.to_camera(posed.landmarks[i]);
  out.kp2d.resize(n_landmarks);
  project_keypoints(p_camera, confidence, out.kp2d);
  apply_vision_failures(episodes, camera, options.vision, motion.fps, p_camera, rng, out.kp2d);
  add_keypoint_noise(options.keypoint_noise_scale, rng, out.kp2d);
}

namespace {

std::vector<float> flatten(std::span<const Mat3f> m) {
  std::vector<float> v;
  v.reserve(m.size() * 9);
  for (const Mat3f& r : m) v.insert(v.end(), r.data(), r.data() + 9);  // row-major storage
  return v;
}

std::vector<float> flatten(std::span<const Vec3f> p) {
  std::vector<float> v;
  v.reserve(p.size() * 3);
  for (const Vec3f& x : p) v.insert(v.end(), {x.x(), x.y(), x.z()});
  return v;
}

}  // namespace

io::NpzFile to_sensor_npz(const SensorSequence& s) {
  io::NpzFile npz("sensors");
  const std::int64_t T = s.frames;
  npz.set("imu_ori", io::NpyArray::from_f32({T, kNumImus, 3, 3}, flatten(s.imu_ori)));
  npz.set("imu_acc", io::NpyArray::from_f32({T, kNumImus, 3}, flatten(s.imu_acc)));
  npz.set("kp2d", io::NpyArray::from_f32({T, kNumLandmarks, 3}, flatten(s.kp2d)));
  const float g[3] = {s.gravity.x(), s.gravity.y(), s.gravity.z()};
  npz.set("gravity", io::NpyArray::from_f32({3}, g));
  npz.set("fps", io::NpyArray::scalar_f64(s.fps));
  // As the authors' reference sequences: a known first translation replaces the first-frame
  // initialisation (spec §5.4 steps 5 and 15).
  npz.set("first_frame", io::NpyArray::scalar_bool(!s.first_tran.has_value()));
  if (s.first_tran) {
    const float f[3] = {s.first_tran->x(), s.first_tran->y(), s.first_tran->z()};
    npz.set("first_tran", io::NpyArray::from_f32({3}, f));
  }
  npz.set("gt_pose", io::NpyArray::from_f32({T, kNumJoints, 3, 3}, flatten(s.gt_pose)));
  npz.set("gt_tran", io::NpyArray::from_f32({T, 3}, flatten(s.gt_tran)));
  npz.set("cam_K", io::NpyArray::from_f32({3, 3}, flatten(std::span<const Mat3f>(&s.camera.K, 1))));
  npz.set("cam_R_cw", io::NpyArray::from_f32({3, 3}, flatten(std::span<const Mat3f>(&s.camera.camera_R_world, 1))));
  npz.set("cam_t_cw", io::NpyArray::from_f32({3}, flatten(std::span<const Vec3f>(&s.camera.camera_t_world, 1))));
  const std::int32_t size[2] = {s.camera.width_px, s.camera.height_px};
  npz.set("image_size", io::NpyArray::from_i32({2}, size));
  const std::int64_t seed = static_cast<std::int64_t>(s.seed);
  npz.set("seed", io::NpyArray::from_i64({}, std::span<const std::int64_t>(&seed, 1)));
  std::vector<std::string> names;
  std::vector<std::int32_t> table;
  for (const FailureEpisode& e : s.episodes) {
    names.push_back(to_string(e));
    table.insert(table.end(), {static_cast<std::int32_t>(e.kind), static_cast<std::int32_t>(e.part), e.first_frame,
                               e.end_frame});
  }
  const auto E = static_cast<std::int64_t>(s.episodes.size());
  npz.set("episodes", io::NpyArray::from_strings({E}, names));
  npz.set("episode_table", io::NpyArray::from_i32({E, 4}, table));
  return npz;
}

}  // namespace robustcap::synth
