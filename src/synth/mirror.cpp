#include "robustcap/synth/mirror.h"

#include <array>

namespace robustcap::synth {
namespace {

constexpr std::array<int, body::kNumJoints> kMirror = {0,  2,  1,  3,  5,  4,  6,  8,  7,  9,  11, 10,
                                                       12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22};

}  // namespace

int mirrored_joint(int joint) noexcept { return kMirror[static_cast<std::size_t>(joint)]; }

motion::Motion mirror_motion(const motion::Motion& motion) {
  motion::Motion out = motion;
  out.source = motion.source + " (mirrored)";
  // M R M with M = diag(-1, 1, 1) negates the entries that mix x with y or z.
  const Mat3f M = Vec3f(-1.0f, 1.0f, 1.0f).asDiagonal();
  for (int t = 0; t < motion.frames(); ++t) {
    const Mat3f* in = motion.frame_rotations(t);
    Mat3f* mirrored = out.frame_rotations(t);
    for (int j = 0; j < body::kNumJoints; ++j) mirrored[mirrored_joint(j)] = M * in[j] * M;
    out.root_positions[t].x() = -motion.root_positions[t].x();
  }
  return out;
}

}  // namespace robustcap::synth
