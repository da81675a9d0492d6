#include "robustcap/motion/resample.h"

#include <cmath>

#include "robustcap/base/error.h"

namespace robustcap::motion {

Motion resample(const Motion& motion, double target_fps) {
  if (!(target_fps > 0) || !std::isfinite(target_fps)) {
    throw Error(ErrorKind::kValue, motion.source + ": expected a target frame rate > 0, got " + std::to_string(target_fps));
  }
  if (!(motion.fps > 0)) {
    throw Error(ErrorKind::kValue, motion.source + ": expected a clip frame rate > 0, got " + std::to_string(motion.fps));
  }
  Motion out;
  out.fps = target_fps;
  out.betas = motion.betas;
  out.gender = motion.gender;
  out.source = motion.source;
  const int n = motion.frames();
  if (n <= 1) {
    out.local_rotations = motion.local_rotations;
    out.root_positions = motion.root_positions;
    return out;
  }
  const int n_out = static_cast<int>(std::llround((n - 1) * target_fps / motion.fps)) + 1;
  out.resize(n_out);
  for (int k = 0; k < n_out; ++k) {
    // Exact rational position; the small epsilon keeps shared time stamps (k * 120 / 60 ...) on
    // their source frame despite rounding.
    const double s = std::min(static_cast<double>(k) * motion.fps / target_fps, static_cast<double>(n - 1));
    int i0 = static_cast<int>(std::floor(s + 1e-9));
    double a = s - i0;
    if (a < 0) a = 0;
    if (i0 >= n - 1) {
      i0 = n - 1;
      a = 0;
    }
    const int i1 = std::min(i0 + 1, n - 1);
    const Mat3f* r0 = motion.frame_rotations(i0);
    const Mat3f* r1 = motion.frame_rotations(i1);
    Mat3f* r = out.frame_rotations(k);
    for (int j = 0; j < body::kNumJoints; ++j) {
      if (a == 0) {
        r[j] = r0[j];
      } else {
        const math::Vec4f q = math::slerp(math::matrix_to_quaternion(r0[j]), math::matrix_to_quaternion(r1[j]),
                                          static_cast<float>(a));
        r[j] = math::quaternion_to_matrix(q);
      }
    }
    out.root_positions[k] = math::lerp(motion.root_positions[i0], motion.root_positions[i1], static_cast<float>(a));
  }
  return out;
}

Motion change_speed(const Motion& motion, double speed) {
  if (!(speed > 0) || !std::isfinite(speed))
    throw Error(ErrorKind::kValue, motion.source + ": expected a speed factor > 0, got " + std::to_string(speed));
  Motion out = resample(motion, motion.fps / speed);
  out.fps = motion.fps;
  return out;
}

}  // namespace robustcap::motion
