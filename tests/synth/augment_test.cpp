// Training augmentation: each one does what it claims (time warp, real-IMU errors, detector
// failures, the clean first pass), and the dataset build reads a tree without aborting on a damaged
// file and writes the same shards whatever the thread count.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <numbers>
#include <random>
#include <set>

#include "robustcap/base/error.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/synth/imu_noise.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/shards.h"
#include "synth/synth_test_util.h"

namespace robustcap::synth {
namespace {

using math::Mat3d;
using math::Vec3d;

const body::BodyModel& model() {
  static const body::BodyModel m = body::BodyModel::default_body();
  return m;
}

motion::Motion walk(int frames, const std::string& name, float turn = 15.0f) {
  WalkOptions w;
  w.frames = frames;
  w.turn_deg_per_s = turn;
  motion::Motion m = make_walking_motion(w);
  m.source = name;
  return m;
}

double angle_between(const Mat3f& a, const Mat3f& b) {
  const double c = std::clamp((static_cast<double>((a.transpose() * b).trace()) - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

// ---- time warp -------------------------------------------------------------------------------

TEST(TimeWarp, KeepsThePathAndDividesTheDurationBySpeed) {
  const motion::Motion m = walk(301, "w");
  for (double speed : {0.8, 1.25}) {
    SCOPED_TRACE(speed);
    const motion::Motion fast = motion::change_speed(m, speed);
    EXPECT_EQ(fast.fps, m.fps);
    EXPECT_NEAR(fast.duration_s(), m.duration_s() / speed, 1.0 / m.fps);
    // Frame k of the warped clip is the original at time k * speed: on the path, never off it.
    for (int k = 0; k < fast.frames(); ++k) {
      const double s = std::min(k * speed, static_cast<double>(m.frames() - 1));
      const int i = static_cast<int>(std::floor(s + 1e-9));
      const double a = s - i;
      const Vec3f expected = i + 1 < m.frames() ? Vec3f(m.root_positions[i] * (1 - a) + m.root_positions[i + 1] * a)
                                                : m.root_positions[i];
      ASSERT_LT((fast.root_positions[k] - expected).norm(), 1e-5f) << "frame " << k;
    }
    // Same start and end, same path length within 1%, speed scaled.
    EXPECT_LT((fast.root_positions.front() - m.root_positions.front()).norm(), 1e-6f);
    EXPECT_LT((fast.root_positions.back() - m.root_positions.back()).norm(), 0.02f);
    const auto length = [](const motion::Motion& x) {
      double l = 0;
      for (int t = 1; t < x.frames(); ++t) l += (x.root_positions[t] - x.root_positions[t - 1]).norm();
      return l;
    };
    EXPECT_NEAR(length(fast), length(m), 0.01 * length(m));
  }
  EXPECT_THROW(motion::change_speed(m, 0.0), Error);
}

// ---- IMU errors ------------------------------------------------------------------------------

VirtualImus clean_imus(const motion::Motion& m) {
  PosedSequence posed;
  pose_sequence(model(), m, posed);
  VirtualImus imus;
  synthesize_imus(posed, {}, imus);
  return imus;
}

ImuNoiseOptions silent() {
  ImuNoiseOptions o;
  o.orientation_offset_deg = 0;
  o.heading_drift_deg_per_sqrt_s = 0;
  o.orientation_white_deg = 0;
  o.acc_white_mps2 = 0;
  o.acc_bias_mps2 = 0;
  o.acc_bias_walk_mps2_per_sqrt_s = 0;
  return o;
}

TEST(ImuNoise, BiasShowsAsTheMeanOffsetItWasGivenInTheSensorFrame) {
  const motion::Motion m = walk(240, "w");
  const VirtualImus clean = clean_imus(m);
  ImuNoiseOptions options = silent();
  options.acc_bias_mps2 = 0.2;
  std::vector<double> biases;
  for (std::uint64_t seed = 0; seed < 40; ++seed) {
    VirtualImus noisy = clean;
    std::mt19937_64 rng(seed);
    apply_imu_noise(options, 60.0, rng, noisy);
    for (int i = 0; i < 6; ++i) {
      // The offset in the sensor frame is the same on every frame: a constant bias.
      Vec3d first = Vec3d::Zero();
      for (int t = 0; t < 240; ++t) {
        const std::size_t k = static_cast<std::size_t>(t) * 6 + i;
        ASSERT_LT((noisy.orientations[k] - clean.orientations[k]).norm(), 1e-5f);
        const Vec3d offset = (clean.orientations[k].transpose() * (noisy.accelerations[k] - clean.accelerations[k])).cast<double>();
        if (t == 0) first = offset;
        ASSERT_LT((offset - first).norm(), 1e-5) << "sensor " << i << " frame " << t;
      }
      for (int a = 0; a < 3; ++a) biases.push_back(first[a]);
    }
  }
  double mean = 0, square = 0;
  for (double b : biases) mean += b / biases.size();
  for (double b : biases) square += (b - mean) * (b - mean) / biases.size();
  EXPECT_NEAR(mean, 0.0, 0.03);               // 720 draws of sd 0.2: the mean is within 4 sd of 0
  EXPECT_NEAR(std::sqrt(square), 0.2, 0.02);  // and the spread is the one given
}

TEST(ImuNoise, WhiteNoiseHasTheGivenStandardDeviation) {
  const motion::Motion m = walk(600, "w");
  const VirtualImus clean = clean_imus(m);
  ImuNoiseOptions options = silent();
  options.acc_white_mps2 = 0.1;
  VirtualImus noisy = clean;
  std::mt19937_64 rng(3);
  apply_imu_noise(options, 60.0, rng, noisy);
  double square = 0, mean = 0;
  const double n = 3.0 * clean.accelerations.size();
  for (std::size_t k = 0; k < clean.accelerations.size(); ++k) {
    const Vec3f d = noisy.accelerations[k] - clean.accelerations[k];
    for (int a = 0; a < 3; ++a) {
      mean += d[a] / n;
      square += d[a] * d[a] / n;
    }
  }
  EXPECT_NEAR(mean, 0.0, 0.005);
  EXPECT_NEAR(std::sqrt(square), 0.1, 0.005);
}

// A sensor whose orientation estimate is off still measures the true specific force in its own
// frame: O'^T (a' - g) = O^T (a - g). So a tilt leaks gravity into the free acceleration.
TEST(ImuNoise, OrientationErrorKeepsTheMeasuredSpecificForceAndLeaksGravity) {
  const motion::Motion m = walk(240, "w");
  const VirtualImus clean = clean_imus(m);
  ImuNoiseOptions options = silent();
  options.orientation_offset_deg = 2.0;
  options.orientation_white_deg = 0.5;
  VirtualImus noisy = clean;
  std::mt19937_64 rng(5);
  apply_imu_noise(options, 60.0, rng, noisy);
  const Vec3d g(0, -9.81, 0);
  double leak_sum = 0, angle_sum = 0;
  for (std::size_t k = 0; k < clean.orientations.size(); ++k) {
    const Vec3d f_true = clean.orientations[k].cast<double>().transpose() * (clean.accelerations[k].cast<double>() - g);
    const Vec3d f_measured = noisy.orientations[k].cast<double>().transpose() * (noisy.accelerations[k].cast<double>() - g);
    ASSERT_LT((f_measured - f_true).norm(), 1e-3 * (1.0 + f_true.norm())) << "sample " << k;
    leak_sum += (noisy.accelerations[k] - clean.accelerations[k]).norm();
    angle_sum += angle_between(noisy.orientations[k], clean.orientations[k]);
  }
  const double mean_angle = angle_sum / clean.orientations.size();
  const double mean_leak = leak_sum / clean.orientations.size();
  // About 2 degrees of error per axis: some 3 degrees in all, and up to |g| sin(angle) of leak.
  EXPECT_GT(mean_angle * 180 / std::numbers::pi, 1.5);
  EXPECT_LT(mean_angle * 180 / std::numbers::pi, 6.0);
  EXPECT_GT(mean_leak, 0.05);
  EXPECT_LT(mean_leak, 9.81 * mean_angle * 1.5);
}

TEST(ImuNoise, HeadingDriftGrowsLikeARandomWalk) {
  const motion::Motion m = walk(601, "w");
  const VirtualImus clean = clean_imus(m);
  ImuNoiseOptions options = silent();
  options.heading_drift_deg_per_sqrt_s = 1.0;
  double square_2s = 0, square_10s = 0;
  constexpr int kSeeds = 60;
  for (int seed = 0; seed < kSeeds; ++seed) {
    VirtualImus noisy = clean;
    std::mt19937_64 rng(seed);
    apply_imu_noise(options, 60.0, rng, noisy);
    const auto heading_error_deg = [&](int t) {
      const std::size_t k = static_cast<std::size_t>(t) * 6;
      const Mat3f E = noisy.orientations[k] * clean.orientations[k].transpose();
      return angle_between(E, Mat3f::Identity()) * 180 / std::numbers::pi;
    };
    square_2s += std::pow(heading_error_deg(120), 2) / kSeeds;
    square_10s += std::pow(heading_error_deg(600), 2) / kSeeds;
  }
  // Variance grows linearly: 1 deg^2/s -> 2 and 10 deg^2.
  EXPECT_NEAR(square_2s, 2.0, 0.8);
  EXPECT_NEAR(square_10s, 10.0, 4.0);
}

TEST(ImuNoise, RejectsNegativeValues) {
  ImuNoiseOptions options;
  options.acc_bias_mps2 = -1;
  EXPECT_THROW(options.validate(), Error);
}

// ---- passes in the shards -----------------------------------------------------------------------

struct ShardClips {
  std::vector<std::int64_t> lengths, passes;
  std::vector<float> speeds;
  std::vector<std::string> vision, sequences;
  std::vector<bool> imu_noise, mirrored;
  std::vector<float> kp2d, ori_root, acc_root;
  std::int64_t frames_per_clip = 0;
};

ShardClips read_all(const std::filesystem::path& dir) {
  ShardClips out;
  for (int s = 0;; ++s) {
    char name[32];
    std::snprintf(name, sizeof name, "shard_%05d.npz", s);
    if (!std::filesystem::exists(dir / name)) break;
    const io::NpzFile npz = io::read_npz(dir / name);
    const auto append = [](auto& to, const auto& from) { to.insert(to.end(), from.begin(), from.end()); };
    append(out.lengths, npz.at("lengths").to_i64());
    append(out.passes, npz.at("pass").to_i64());
    const auto speeds = npz.f32("speed", {-1});
    append(out.speeds, speeds);
    append(out.vision, npz.at("vision_failure").to_strings());
    append(out.sequences, npz.at("sequence").to_strings());
    for (auto b : npz.at("imu_noise").to_i64()) out.imu_noise.push_back(b != 0);
    for (auto b : npz.at("mirrored").to_i64()) out.mirrored.push_back(b != 0);
    const auto& kp = npz.at("kp2d_raw");
    out.frames_per_clip = kp.shape[1];
    append(out.kp2d, npz.f32("kp2d_raw", {-1, out.frames_per_clip, 33, 3}));
    append(out.ori_root, npz.f32("ori_root", {-1, out.frames_per_clip, 6, 3, 3}));
    append(out.acc_root, npz.f32("acc_root", {-1, out.frames_per_clip, 6, 3}));
  }
  return out;
}

LoadedMotion loaded(motion::Motion m) {
  LoadedMotion l;
  l.motion = std::move(m);
  l.flavour = "procedural";
  return l;
}

TEST(Augment, FirstPassIsCleanAndLaterPassesDrawEveryAugmentation) {
  testing::ScratchDir dir("augment");
  ShardOptions options;
  options.clip_frames = 60;
  options.clips_per_shard = 16;
  options.seed = 4;
  options.mirror = true;
  options.augment.copies = 3;
  options.augment.speed_min = 0.8;
  options.augment.speed_max = 1.25;
  options.augment.imu_noise = true;
  options.augment.vision_failure_share = 1.0;
  const motion::Motion m = walk(482, "w");  // 480 frames after trimming: 8 clips at speed 1
  const std::vector<std::filesystem::path> files = {"w"};
  const DatasetProgress p =
      build_dataset(files, [&](const std::filesystem::path&) { return loaded(m); }, model(), nullptr, dir.path(), options, {});
  const ShardClips clips = read_all(dir.path());
  ASSERT_EQ(static_cast<int>(clips.lengths.size()), p.clips);
  std::array<std::int64_t, 3> frames_per_pass{};
  std::set<float> speeds;
  for (std::size_t c = 0; c < clips.lengths.size(); ++c) {
    const auto pass = clips.passes[c];
    if (!clips.mirrored[c]) frames_per_pass[pass] += clips.lengths[c];
    if (pass == 0) {
      EXPECT_EQ(clips.speeds[c], 1.0f);
      EXPECT_FALSE(clips.imu_noise[c]);
      EXPECT_EQ(clips.vision[c], "none");
    } else {
      EXPECT_GE(clips.speeds[c], 0.8f);
      EXPECT_LE(clips.speeds[c], 1.25f);
      EXPECT_NE(clips.speeds[c], 1.0f);
      EXPECT_TRUE(clips.imu_noise[c]);
      EXPECT_TRUE(clips.vision[c] == "light" || clips.vision[c] == "heavy") << clips.vision[c];
      speeds.insert(clips.speeds[c]);
    }
    // The pelvis IMU defines the root frame, with or without errors.
    for (int f = 0; f < clips.lengths[c]; ++f) {
      const std::size_t at = ((c * clips.frames_per_clip + f) * 6 + 5) * 9;
      const Mat3f o = Eigen::Map<const Mat3f>(clips.ori_root.data() + at);
      ASSERT_TRUE(o.isIdentity(1e-6f));
    }
  }
  EXPECT_EQ(speeds.size(), 2u);  // one speed per pass, the same for the mirrored copy
  EXPECT_EQ(frames_per_pass[0], 480);
  // A warped pass covers the motion in duration / speed.
  for (int pass = 1; pass < 3; ++pass) {
    float speed = 0;
    for (std::size_t c = 0; c < clips.lengths.size(); ++c)
      if (clips.passes[c] == pass) speed = clips.speeds[c];
    EXPECT_NEAR(static_cast<double>(frames_per_pass[pass]), 480.0 / speed, 3.0) << "pass " << pass;
  }
}

TEST(Augment, DetectorFailuresLowerTheConfidenceOfTheirClips) {
  testing::ScratchDir dir("augment_vision");
  ShardOptions options;
  options.clip_frames = 120;
  options.seed = 8;
  options.augment.copies = 2;
  options.augment.vision_failure_share = 1.0;
  const std::vector<std::filesystem::path> files = {"a"};
  const motion::Motion m = walk(1202, "a");
  build_dataset(files, [&](const std::filesystem::path&) { return loaded(m); }, model(), nullptr, dir.path(), options, {});
  const ShardClips clips = read_all(dir.path());
  double clean_sum = 0, failed_sum = 0;
  int clean_n = 0, failed_n = 0;
  for (std::size_t c = 0; c < clips.lengths.size(); ++c) {
    for (int f = 0; f < clips.lengths[c]; ++f) {
      double mean = 0;
      for (int n = 0; n < 33; ++n) mean += clips.kp2d[((c * clips.frames_per_clip + f) * 33 + n) * 3 + 2] / 33.0;
      (clips.vision[c] == "none" ? clean_sum : failed_sum) += mean;
      ++(clips.vision[c] == "none" ? clean_n : failed_n);
    }
  }
  ASSERT_GT(clean_n, 0);
  ASSERT_GT(failed_n, 0);
  EXPECT_GT(clean_sum / clean_n, 0.8);                       // clean clips: the top regime
  EXPECT_LT(failed_sum / failed_n, clean_sum / clean_n - 0.05);
}

// The random heading of spec §6.7: the camera's yaw about the vertical, relative to the world the
// motion is in, spans the configured range (and is fixed when the range is zero).
TEST(Augment, CameraHeadingSpansTheConfiguredYaw) {
  const motion::Motion m = walk(2002, "w", 0.0f);
  for (double yaw_deg : {0.0, 60.0, 180.0}) {
    SCOPED_TRACE(yaw_deg);
    testing::ScratchDir dir("heading_" + std::to_string(static_cast<int>(yaw_deg)));
    ShardOptions options;
    options.clip_frames = 20;
    options.clips_per_shard = 200;
    options.seed = 3;
    options.camera.yaw = {-yaw_deg, yaw_deg};
    const std::vector<std::filesystem::path> files = {"w"};
    build_dataset(files, [&](const std::filesystem::path&) { return loaded(m); }, model(), nullptr, dir.path(), options, {});
    const io::NpzFile shard = io::read_npz(dir.path() / "shard_00000.npz");
    const auto R = shard.f32("cam_R_cw", {-1, 3, 3});
    double lo = 1e9, hi = -1e9;
    for (std::size_t c = 0; c < R.size() / 9; ++c) {
      // The viewing direction (camera z) in the world, R_CW^T e_z; R_WC0 = diag(-1,-1,1) looks along +z.
      const Mat3f R_cw = Eigen::Map<const Mat3f>(R.data() + c * 9);
      const Vec3f view = R_cw.transpose() * Vec3f::UnitZ();
      const double heading = std::atan2(view.x(), view.z()) * 180 / std::numbers::pi;
      lo = std::min(lo, heading);
      hi = std::max(hi, heading);
    }
    EXPECT_GE(lo, -yaw_deg - 6.0);  // roll and pitch tilt the view a few degrees
    EXPECT_LE(hi, yaw_deg + 6.0);
    if (yaw_deg > 0) {
      EXPECT_LT(lo, -0.8 * yaw_deg);  // 100 clips fill the range
      EXPECT_GT(hi, 0.8 * yaw_deg);
    }
  }
}

// ---- the dataset build ---------------------------------------------------------------------------

std::string read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(Dataset, SkipsADamagedFileWithItsReasonAndReadsTheRest) {
  testing::ScratchDir tree("dataset_tree");
  testing::ScratchDir out("dataset_out");
  std::filesystem::create_directories(tree.path() / "02");
  std::filesystem::copy_file(ROBUSTCAP_SOURCE_DIR "/data/cmu/02_01.bvh", tree.path() / "02" / "02_01.bvh");
  std::filesystem::copy_file(ROBUSTCAP_TEST_DATA_DIR "/motion/broken/nan_value.bvh", tree.path() / "02" / "02_99.bvh");
  std::filesystem::copy_file(ROBUSTCAP_TEST_DATA_DIR "/motion/corpus/10_04_start.bvh", tree.path() / "10_04_start.bvh");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::recursive_directory_iterator(tree.path())) files.push_back(e.path());
  files.erase(std::remove_if(files.begin(), files.end(), [](const auto& p) { return p.extension() != ".bvh"; }), files.end());
  std::sort(files.begin(), files.end());
  ShardOptions options;
  options.clip_frames = 50;
  std::vector<std::string> reasons;
  DatasetCallbacks callbacks;
  callbacks.on_skip = [&](const std::filesystem::path&, const std::string& why) { reasons.push_back(why); };
  const DatasetProgress p = build_dataset(
      files,
      [&](const std::filesystem::path& f) {
        motion::LoadReport report;
        LoadedMotion l;
        l.motion = motion::load_motion(f, model(), {}, &report);
        l.flavour = report.flavour;
        return l;
      },
      model(), nullptr, out.path(), options, callbacks);
  EXPECT_EQ(p.files_done, 3);
  EXPECT_EQ(p.skipped, 1);
  ASSERT_EQ(reasons.size(), 1u);
  EXPECT_NE(reasons[0].find("02_99.bvh:34"), std::string::npos) << reasons[0];
  EXPECT_NE(reasons[0].find("expected a finite number"), std::string::npos) << reasons[0];
  // 02_01 (343 frames at 120 fps -> 172 at 60, 170 after trimming: 50 50 50 20) and the Daz
  // excerpt (80 frames, 5 of them the ramp from the rest pose: 38 at 60, 36 after trimming).
  EXPECT_EQ(p.clips, 5);
  EXPECT_EQ(p.frames, 170 + 36);
  ASSERT_EQ(p.flavours.size(), 2u);
  EXPECT_EQ(p.flavours[0].first, "cmu-motionbuilder-v2");
  EXPECT_EQ(p.flavours[1].first, "daz");
}

TEST(Dataset, ShardsDoNotDependOnTheThreadCount) {
  ShardOptions options;
  options.clip_frames = 40;
  options.clips_per_shard = 5;
  options.seed = 2;
  options.mirror = true;
  options.augment.copies = 2;
  options.augment.speed_min = 0.9;
  options.augment.speed_max = 1.1;
  options.augment.imu_noise = true;
  options.augment.vision_failure_share = 0.5;
  std::vector<std::filesystem::path> files;
  std::vector<motion::Motion> motions;
  for (int i = 0; i < 5; ++i) {
    files.emplace_back("walk_" + std::to_string(i));
    motions.push_back(walk(150 + 30 * i, files.back().string(), 10.0f * i));
  }
  const auto load = [&](const std::filesystem::path& f) {
    for (std::size_t i = 0; i < files.size(); ++i)
      if (files[i] == f) return loaded(motions[i]);
    throw Error(ErrorKind::kIo, f.string() + ": unknown");
  };
  testing::ScratchDir one("threads_1");
  testing::ScratchDir three("threads_3");
  const DatasetProgress a = build_dataset(files, load, model(), nullptr, one.path(), options, {}, 1);
  const DatasetProgress b = build_dataset(files, load, model(), nullptr, three.path(), options, {}, 3);
  ASSERT_EQ(a.clips, b.clips);
  ASSERT_GT(a.shards, 2);
  for (int s = 0; s < a.shards; ++s) {
    char name[32];
    std::snprintf(name, sizeof name, "shard_%05d.npz", s);
    EXPECT_EQ(read_bytes(one.path() / name), read_bytes(three.path() / name)) << name;
  }
}

TEST(AugmentOptions, RejectsInvalidValues) {
  AugmentOptions o;
  o.copies = 0;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.speed_min = 1.2;
  o.speed_max = 0.8;
  EXPECT_THROW(o.validate(), Error);
  o = {};
  o.vision_failure_share = 1.5;
  EXPECT_THROW(o.validate(), Error);
}

}  // namespace
}  // namespace robustcap::synth
