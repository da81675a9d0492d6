// Vision-failure episodes: parsing, presets and the confidence regime each one produces.
#include "robustcap/synth/vision_failure.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <numeric>

#include "robustcap/base/error.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"
#include "synth/synth_test_util.h"

namespace robustcap::synth {
namespace {

constexpr int kL = 33;

motion::Motion test_walk(int frames = 720) {
  WalkOptions walk;
  walk.frames = frames;
  walk.speed_mps = 0.3f;
  walk.turn_deg_per_s = 20.0f;
  return make_walking_motion(walk);
}

SensorSequence synthesize(const std::vector<FailureEpisode>& episodes, const Camera& camera = testing::front_camera(),
                          std::uint64_t seed = 1, int frames = 720) {
  static const body::BodyModel model = body::BodyModel::default_body();
  SensorSequence out;
  std::mt19937_64 rng(seed);
  synthesize_sensors(model, test_walk(frames), camera, episodes, nullptr, SensorSynthesisOptions{}, rng, out);
  return out;
}

float mean_confidence(const SensorSequence& s, int t) {
  float sum = 0.0f;
  for (int n = 0; n < kL; ++n) sum += s.kp2d[t * kL + n].z();
  return sum / kL;
}

TEST(ParseFailureEpisodes, ReadsTheDocumentedList) {
  const auto e = parse_failure_episodes("occlude:left_arm:120-200, dark:300-360,lost:400-430,out:500-560");
  ASSERT_EQ(e.size(), 4u);
  EXPECT_EQ(e[0], (FailureEpisode{FailureKind::kOcclude, BodyPart::kLeftArm, 120, 200}));
  EXPECT_EQ(e[1].kind, FailureKind::kDark);
  EXPECT_EQ(e[1].first_frame, 300);
  EXPECT_EQ(e[1].end_frame, 360);
  EXPECT_EQ(e[2].kind, FailureKind::kLost);
  EXPECT_EQ(e[3].kind, FailureKind::kOut);
  EXPECT_EQ(to_string(e[0]), "occlude:left_arm:120-200");
  EXPECT_EQ(to_string(e[3]), "out:500-560");
  for (const auto& episode : e) EXPECT_EQ(parse_failure_episodes(to_string(episode))[0], episode);
  EXPECT_TRUE(parse_failure_episodes("").empty());
}

void expect_parse_error(const std::string& text, ErrorKind kind, const std::string& fragment) {
  try {
    parse_failure_episodes(text);
    FAIL() << "expected an error for " << text;
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(ParseFailureEpisodes, RejectsMalformedItemsNamingThem) {
  expect_parse_error("dark:1-5,fog:10-20", ErrorKind::kFormat, "item 2 'fog:10-20': expected a kind");
  expect_parse_error("occlude:tail:1-5", ErrorKind::kFormat, "expected a part");
  expect_parse_error("occlude:1-5", ErrorKind::kFormat, "expected occlude:PART:FIRST-END, got 2 fields");
  expect_parse_error("dark:left_arm:1-5", ErrorKind::kFormat, "expected dark:FIRST-END, got 3 fields");
  expect_parse_error("dark:10", ErrorKind::kFormat, "expected a frame range FIRST-END, got '10'");
  expect_parse_error("dark:a-b", ErrorKind::kFormat, "FIRST-END");
  expect_parse_error("dark:360-300", ErrorKind::kValue, "got 360-300");
  expect_parse_error("lost:5-5", ErrorKind::kValue, "0 <= FIRST < END");
  expect_parse_error("dark:1-5,", ErrorKind::kFormat, "item 2");
}

TEST(FailurePresets, NamesAndFit) {
  std::mt19937_64 rng(1);
  EXPECT_TRUE(preset_failure_episodes("none", 600, 60.0, rng).empty());
  EXPECT_THROW(preset_failure_episodes("medium", 600, 60.0, rng), Error);
  EXPECT_THROW(failure_episodes_from_text("medium", 600, 60.0, rng), Error);
  EXPECT_EQ(failure_episodes_from_text("dark:1-5", 600, 60.0, rng).size(), 1u);
  for (int frames : {60, 200, 600, 3000}) {
    for (const char* preset : {"light", "heavy"}) {
      const auto episodes = preset_failure_episodes(preset, frames, 60.0, rng);
      EXPECT_FALSE(episodes.empty()) << preset << " " << frames;
      EXPECT_NO_THROW(check_episodes_fit(episodes, frames));
    }
  }
  const std::vector<FailureEpisode> late = {{FailureKind::kLost, BodyPart::kLeftArm, 400, 430}};
  try {
    check_episodes_fit(late, 300);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'lost:400-430' ends at frame 430"), std::string::npos) << e.what();
  }
}

TEST(VisionFailures, CleanClipIsInTheTopRegime) {
  const SensorSequence s = synthesize({});
  int top = 0;
  for (int t = 0; t < s.frames; ++t) top += mean_confidence(s, t) >= 0.8f;
  EXPECT_GT(top, s.frames * 95 / 100);
}

// One limb occluded: the middle regime, only that limb's landmarks change, only in the episode.
TEST(VisionFailures, LimbOcclusionGivesTheMiddleRegimeAndTouchesOnlyThatLimb) {
  const SensorSequence clean = synthesize({});
  const SensorSequence s = synthesize(parse_failure_episodes("occlude:left_arm:120-240"));
  for (int t = 0; t < s.frames; ++t) {
    const bool inside = t >= 120 && t < 240;
    if (t >= 130 && t < 230) {
      EXPECT_GE(mean_confidence(s, t), 0.7f) << t;
      EXPECT_LT(mean_confidence(s, t), 0.8f) << t;
    }
    for (int n = 0; n < kL; ++n) {
      const Vec3f& a = s.kp2d[t * kL + n];
      const Vec3f& b = clean.kp2d[t * kL + n];
      if (inside && part_contains(BodyPart::kLeftArm, n)) {
        if (t >= 130 && t < 230) EXPECT_LT(a.z(), 0.5f) << t << " " << n;
      } else {
        ASSERT_EQ(a, b) << t << " " << n;
      }
    }
  }
  // The occluded landmarks drift away from the truth as a detector's guesses do.
  double drift = 0.0;
  for (int t = 130; t < 230; ++t) drift += (s.kp2d[t * kL + 15] - clean.kp2d[t * kL + 15]).head<2>().norm();
  EXPECT_GT(drift / 100, 0.01);
}

TEST(VisionFailures, TwoLimbsAndDarkGiveTheLowRegime) {
  const SensorSequence s =
      synthesize(parse_failure_episodes("occlude:left_arm:100-200,occlude:right_leg:100-200,dark:300-360"));
  const SensorSequence clean = synthesize({});
  for (int t = 110; t < 190; ++t) EXPECT_LT(mean_confidence(s, t), 0.7f) << t;
  for (int t = 310; t < 350; ++t) {
    EXPECT_LT(mean_confidence(s, t), 0.7f) << t;
    for (int n = 0; n < kL; ++n) EXPECT_LT(s.kp2d[t * kL + n].z(), clean.kp2d[t * kL + n].z()) << t << " " << n;
  }
}

TEST(VisionFailures, LostGivesRandomInImagePointsWithZeroConfidence) {
  const Camera camera = testing::front_camera();
  const SensorSequence s = synthesize(parse_failure_episodes("lost:400-430"), camera);
  for (int t = 400; t < 430; ++t) {
    for (int n = 0; n < kL; ++n) {
      const Vec3f& k = s.kp2d[t * kL + n];
      EXPECT_EQ(k.z(), 0.0f);
      const Vec2f uv = camera.plane_to_pixel(k.head<2>());
      // Noise of sd 0.003 on the plane is ~3 px: allow a margin around the image.
      EXPECT_GT(uv.x(), -20.0f);
      EXPECT_LT(uv.x(), 1940.0f);
      EXPECT_GT(uv.y(), -20.0f);
      EXPECT_LT(uv.y(), 1100.0f);
    }
  }
  EXPECT_GT(mean_confidence(s, 399), 0.5f);
  EXPECT_GT(mean_confidence(s, 430), 0.5f);
}

TEST(VisionFailures, OutOfViewSweepsThroughPartialToLost) {
  const SensorSequence s = synthesize(parse_failure_episodes("out:450-570"));
  int partial = 0, lost = 0;
  for (int t = 450; t < 570; ++t) {
    int low = 0;
    for (int n = 0; n < kL; ++n) low += s.kp2d[t * kL + n].z() < 0.3f;
    if (low > 0 && low < kL) ++partial;
    if (mean_confidence(s, t) == 0.0f) ++lost;
  }
  EXPECT_GT(partial, 20);
  EXPECT_GT(lost, 20);
  EXPECT_EQ(mean_confidence(s, 510), 0.0f);  // the middle third is fully out
  EXPECT_GT(mean_confidence(s, 449), 0.8f);
}

// Without any episode, landmarks the image does not contain lose confidence.
TEST(VisionFailures, LandmarksOutsideTheImageLoseConfidence) {
  Camera camera = testing::front_camera();
  camera.camera_t_world.x() = -3.0f;  // the person stands near the image's left edge
  const SensorSequence s = synthesize({}, camera, 2, 120);
  int outside = 0, inside = 0;
  for (int t = 0; t < s.frames; ++t) {
    for (int n = 0; n < kL; ++n) {
      const Vec3f& k = s.kp2d[t * kL + n];
      const float u = camera.plane_to_pixel(k.head<2>()).x();
      if (u < -40.0f) {
        ++outside;
        EXPECT_LT(k.z(), 0.5f);
      } else if (u > 40.0f) {
        ++inside;
      }
    }
  }
  EXPECT_GT(outside, 0);
  EXPECT_GT(inside, 0);
}

TEST(VisionFailures, HeavyPresetVisitsAllThreeRegimes) {
  std::mt19937_64 rng(4);
  const auto episodes = preset_failure_episodes("heavy", 720, 60.0, rng);
  const SensorSequence s = synthesize(episodes);
  int low = 0, mid = 0, high = 0;
  for (int t = 0; t < s.frames; ++t) {
    const float c = mean_confidence(s, t);
    (c < 0.7f ? low : c < 0.8f ? mid : high)++;
  }
  std::printf("heavy preset, procedural walk, 720 frames: <0.7: %d, 0.7-0.8: %d, >=0.8: %d\n", low, mid, high);
  EXPECT_GT(low, 10);
  EXPECT_GT(mid, 10);
  EXPECT_GT(high, 10);
}

TEST(VisionFailures, LightPresetAffectsAFewFrames) {
  std::mt19937_64 rng(4);
  const auto episodes = preset_failure_episodes("light", 1200, 60.0, rng);
  std::vector<bool> hit(1200, false);
  for (const auto& e : episodes) {
    for (int t = e.first_frame; t < e.end_frame; ++t) hit[t] = true;
  }
  const int affected = static_cast<int>(std::count(hit.begin(), hit.end(), true));
  EXPECT_GT(affected, 1200 * 5 / 100);
  EXPECT_LT(affected, 1200 * 20 / 100);
}

TEST(VisionFailureOptions, RejectsInvalidValues) {
  VisionFailureOptions options;
  options.occluded_median = 0.0f;
  EXPECT_THROW(options.validate(), Error);
  options = {};
  options.drift_correlation_time_s = -1.0f;
  EXPECT_THROW(options.validate(), Error);
}

}  // namespace
}  // namespace robustcap::synth
