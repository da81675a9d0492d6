#include "robustcap/motion/amass.h"

#include <cmath>

#include "robustcap/base/error.h"

namespace robustcap::motion {

Mat3f amass_z_up_to_y_up() noexcept {
  Mat3f R;
  R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  return R;
}

bool is_amass_layout(const io::NpzFile& npz) noexcept { return npz.contains("poses") && npz.contains("trans"); }

Motion motion_from_amass(const io::NpzFile& npz, const body::BodyModel& body) {
  const std::string& src = npz.source();
  const io::NpyArray& poses_array = npz.at("poses");
  if (poses_array.shape.size() != 2 || (poses_array.shape[1] != 156 && poses_array.shape[1] != 72)) {
    throw Error(ErrorKind::kShape, src + ": poses is " + poses_array.shape_text() + ", expected [T,156] or [T,72]");
  }
  const int frames = static_cast<int>(poses_array.shape[0]);
  const int width = static_cast<int>(poses_array.shape[1]);
  const std::vector<float> poses = poses_array.to_f32("poses");
  const std::vector<float> trans = npz.f32("trans", {frames, 3});
  double fps = 0;
  if (const io::NpyArray* a = npz.find("mocap_framerate")) {
    fps = a->scalar("mocap_framerate");
  } else if (const io::NpyArray* b = npz.find("mocap_frame_rate")) {
    fps = b->scalar("mocap_frame_rate");
  } else {
    throw Error(ErrorKind::kMissing, src + ": no frame rate: expected 'mocap_framerate' or 'mocap_frame_rate'");
  }
  if (!(fps > 0) || !std::isfinite(fps)) {
    throw Error(ErrorKind::kValue, src + ": expected a frame rate > 0, got " + std::to_string(fps));
  }
  for (float v : poses) {
    if (!std::isfinite(v)) throw Error(ErrorKind::kValue, src + ": poses holds a non-finite value");
  }
  for (float v : trans) {
    if (!std::isfinite(v)) throw Error(ErrorKind::kValue, src + ": trans holds a non-finite value");
  }
  Motion motion;
  motion.fps = fps;
  motion.source = src;
  if (const io::NpyArray* betas = npz.find("betas")) {
    motion.betas = betas->to_f32("betas");
    if (motion.betas.size() > 10) motion.betas.resize(10);  // spec §6.3: first 10
  }
  if (const io::NpyArray* gender = npz.find("gender")) {
    if (!gender->is_numeric()) {
      auto strings = gender->to_strings("gender");
      if (!strings.empty()) motion.gender = strings[0];
    }
  }
  motion.resize(frames);
  const Mat3f R_fix = amass_z_up_to_y_up();
  const Vec3f& pelvis = body.pelvis_offset();
  constexpr int kSmplhRightHand = 37;  // first right-hand joint of SMPL-H
  for (int f = 0; f < frames; ++f) {
    const float* p = poses.data() + static_cast<std::size_t>(f) * width;
    Mat3f* out = motion.frame_rotations(f);
    for (int j = 0; j < body::kNumJoints; ++j) {
      const int source_joint = (width == 156 && j == body::index(body::Joint::kRightHand)) ? kSmplhRightHand : j;
      const Vec3f aa(p[3 * source_joint], p[3 * source_joint + 1], p[3 * source_joint + 2]);
      out[j] = math::axis_angle_to_matrix(aa);
    }
    out[0] = R_fix * out[0];
    const Vec3f t(trans[3 * f], trans[3 * f + 1], trans[3 * f + 2]);
    motion.root_positions[f] = R_fix * (t + pelvis);
  }
  return motion;
}

Motion read_amass(const std::filesystem::path& path, const body::BodyModel& body) {
  Motion m = motion_from_amass(io::read_npz(path), body);
  m.source = path.filename().string();
  return m;
}

io::NpzFile motion_to_amass(const Motion& motion, const body::BodyModel& body) {
  const int frames = motion.frames();
  std::vector<float> poses(static_cast<std::size_t>(frames) * 72);
  std::vector<float> trans(static_cast<std::size_t>(frames) * 3);
  const Mat3f R_unfix = amass_z_up_to_y_up().transpose();
  const Vec3f& pelvis = body.pelvis_offset();
  for (int f = 0; f < frames; ++f) {
    const Mat3f* r = motion.frame_rotations(f);
    for (int j = 0; j < body::kNumJoints; ++j) {
      const Mat3f R = j == 0 ? Mat3f(R_unfix * r[0]) : r[j];
      const Vec3f aa = math::matrix_to_axis_angle(R);
      for (int k = 0; k < 3; ++k) poses[static_cast<std::size_t>(f) * 72 + 3 * j + k] = aa[k];
    }
    const Vec3f t = R_unfix * motion.root_positions[f] - pelvis;
    for (int k = 0; k < 3; ++k) trans[3 * f + k] = t[k];
  }
  std::vector<float> betas = motion.betas;
  betas.resize(10, 0.0f);
  io::NpzFile npz(motion.source);
  npz.set("poses", io::NpyArray::from_f32({frames, 72}, poses));
  npz.set("trans", io::NpyArray::from_f32({frames, 3}, trans));
  npz.set("betas", io::NpyArray::from_f32({10}, betas));
  npz.set("gender", io::NpyArray::from_string(motion.gender));
  npz.set("mocap_framerate", io::NpyArray::scalar_f64(motion.fps));
  return npz;
}

void write_amass(const std::filesystem::path& path, const Motion& motion, const body::BodyModel& body) {
  io::write_npz(path, motion_to_amass(motion, body));
}

}  // namespace robustcap::motion
