// Synthesis on a real CMU clip read through the motion layer.
#include <gtest/gtest.h>

#include <cstdio>

#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::synth {
namespace {

TEST(CmuClip, HeavyPresetVisitsAllThreeConfidenceRegimes) {
  const body::BodyModel model = body::BodyModel::default_body();
  motion::Motion m = motion::load_motion(std::string(ROBUSTCAP_TEST_DATA_DIR) + "/synth/cmu/02_01.bvh", model);
  m = motion::resample(m, 60.0);
  ASSERT_GT(m.frames(), 120);
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    std::mt19937_64 rng(seed);
    PosedSequence posed;
    pose_sequence(model, m, posed);
    const Camera camera = random_camera({}, posed.joints, posed.joints[0], rng);
    const auto episodes = preset_failure_episodes("heavy", m.frames(), m.fps, rng);
    SensorSequence s;
    synthesize_sensors(model, m, camera, episodes, nullptr, {}, rng, s);
    int low = 0, mid = 0, high = 0;
    for (int t = 0; t < s.frames; ++t) {
      float c = 0.0f;
      for (int n = 0; n < 33; ++n) c += s.kp2d[t * 33 + n].z();
      c /= 33.0f;
      (c < 0.7f ? low : c < 0.8f ? mid : high)++;
    }
    std::printf("heavy preset, CMU 02_01 (%d frames, seed %llu): <0.7: %d, 0.7-0.8: %d, >=0.8: %d\n", s.frames,
                static_cast<unsigned long long>(seed), low, mid, high);
    EXPECT_GT(low, 0) << seed;
    EXPECT_GT(mid, 0) << seed;
    EXPECT_GT(high, 0) << seed;
  }
}

}  // namespace
}  // namespace robustcap::synth
