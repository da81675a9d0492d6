// Confidence sources: the parametric MediaPipe-like model and the recorded bank (spec §6.7 step 6).
#include "robustcap/synth/confidence_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"
#include "synth/synth_test_util.h"

namespace robustcap::synth {
namespace {

constexpr int kL = 33;

double group_median(const std::vector<float>& c, int frames, LandmarkGroup group) {
  std::vector<float> v;
  for (int t = 0; t < frames; ++t) {
    for (int n = 0; n < kL; ++n) {
      if (landmark_group(n) == group) v.push_back(c[t * kL + n]);
    }
  }
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double autocorrelation(const std::vector<float>& c, int frames, int landmark, int lag) {
  double mean = 0;
  for (int t = 0; t < frames; ++t) mean += c[t * kL + landmark];
  mean /= frames;
  double num = 0, den = 0;
  for (int t = 0; t < frames; ++t) {
    const double d = c[t * kL + landmark] - mean;
    den += d * d;
    if (t + lag < frames) num += d * (c[(t + lag) * kL + landmark] - mean);
  }
  return num / den;
}

TEST(ConfidenceModel, GroupLevelsMatchTheOptionsAndFaceAndHandsAreLower) {
  const ConfidenceModelOptions options;
  const int frames = 60 * 300;
  std::vector<float> c(frames * kL);
  std::mt19937_64 rng(5);
  sample_confidences(options, nullptr, frames, 60.0, rng, c);
  for (float v : c) ASSERT_TRUE(v > 0.0f && v < 1.0f);
  for (int g = 0; g < kNumLandmarkGroups; ++g) {
    EXPECT_NEAR(group_median(c, frames, static_cast<LandmarkGroup>(g)), options.group_median[g], 0.02) << g;
  }
  EXPECT_LT(group_median(c, frames, LandmarkGroup::kFace), group_median(c, frames, LandmarkGroup::kTorso));
  EXPECT_LT(group_median(c, frames, LandmarkGroup::kHand), group_median(c, frames, LandmarkGroup::kArm));
  // A clean clip sits in the estimator's top regime on average.
  double mean = 0;
  for (float v : c) mean += v;
  EXPECT_GT(mean / c.size(), 0.8);
}

TEST(ConfidenceModel, IsCorrelatedOverTimeWithTheConfiguredTimeConstant) {
  ConfidenceModelOptions options;
  options.shared_logit_sd = 0.0f;  // isolate the per-landmark process
  const int frames = 60 * 400;
  std::vector<float> c(frames * kL);
  std::mt19937_64 rng(6);
  sample_confidences(options, nullptr, frames, 60.0, rng, c);
  const double r1 = autocorrelation(c, frames, 13, 1);
  const double r_tau = autocorrelation(c, frames, 13, static_cast<int>(options.correlation_time_s * 60));
  const double r_far = autocorrelation(c, frames, 13, 600);
  EXPECT_GT(r1, 0.9);
  EXPECT_NEAR(r_tau, std::exp(-1.0), 0.12);  // AR(1): exp(-lag / tau) (sigmoid bends it a little)
  EXPECT_LT(std::abs(r_far), 0.1);
}

TEST(ConfidenceModel, SameSeedSameValues) {
  std::vector<float> a(100 * kL), b(100 * kL), c(100 * kL);
  std::mt19937_64 ra(9), rb(9), rc(10);
  sample_confidences({}, nullptr, 100, 60.0, ra, a);
  sample_confidences({}, nullptr, 100, 60.0, rb, b);
  sample_confidences({}, nullptr, 100, 60.0, rc, c);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(ConfidenceModel, RejectsInvalidOptions) {
  ConfidenceModelOptions options;
  options.group_median[2] = 1.0f;
  EXPECT_THROW(options.validate(), Error);
  options = {};
  options.group_logit_sd[0] = -1.0f;
  EXPECT_THROW(options.validate(), Error);
  options = {};
  options.correlation_time_s = 0.0f;
  EXPECT_THROW(options.validate(), Error);
}

// Spec §6.7 step 6: T distinct bank frames, one per output frame.
TEST(ConfidenceBank, DrawsDistinctFramesWithoutReplacement) {
  const int N = 50;
  std::vector<float> values(N * kL);
  for (int i = 0; i < N; ++i) {
    for (int n = 0; n < kL; ++n) values[i * kL + n] = static_cast<float>(i) / N;  // row i is recognisable
  }
  const ConfidenceBank bank = ConfidenceBank::from_values(values, N, "bank");
  std::vector<float> c(40 * kL);
  std::mt19937_64 rng(3);
  sample_confidences({}, &bank, 40, 60.0, rng, c);
  std::set<int> rows;
  for (int t = 0; t < 40; ++t) {
    const int row = static_cast<int>(std::lround(c[t * kL] * N));
    for (int n = 0; n < kL; ++n) ASSERT_EQ(c[t * kL + n], values[row * kL]);
    rows.insert(row);
  }
  EXPECT_EQ(rows.size(), 40u);
  // Longer than the bank: every bank frame appears once per pass.
  std::vector<float> longer(2 * N * kL);
  sample_confidences({}, &bank, 2 * N, 60.0, rng, longer);
  std::vector<int> count(N, 0);
  for (int t = 0; t < 2 * N; ++t) ++count[static_cast<int>(std::lround(longer[t * kL] * N))];
  for (int k : count) EXPECT_EQ(k, 2);
}

TEST(ConfidenceBank, LoadsNpyInBothLayouts) {
  testing::ScratchDir dir("bank");
  std::vector<double> values(4 * kL, 0.75);
  io::write_npy(dir.path() / "a.npy", io::NpyArray::from_f64({4, kL}, values));
  io::write_npy(dir.path() / "b.npy", io::NpyArray::from_f64({4, kL, 1}, values));
  EXPECT_EQ(ConfidenceBank::load_npy(dir.path() / "a.npy").frames(), 4);
  const ConfidenceBank b = ConfidenceBank::load_npy(dir.path() / "b.npy");
  EXPECT_EQ(b.frames(), 4);
  EXPECT_FLOAT_EQ(b.frame(3)[32], 0.75f);
}

void expect_bank_error(const std::filesystem::path& path, ErrorKind kind, const std::string& fragment) {
  try {
    ConfidenceBank::load_npy(path);
    FAIL() << "expected an error for " << path;
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path.filename().string()), std::string::npos) << e.what();
  }
}

TEST(ConfidenceBank, RejectsMalformedBanks) {
  testing::ScratchDir dir("bank_bad");
  std::vector<float> v(4 * 17, 0.5f);
  io::write_npy(dir.path() / "shape.npy", io::NpyArray::from_f32({4, 17}, v));
  expect_bank_error(dir.path() / "shape.npy", ErrorKind::kShape, "expected [N,33]");
  io::write_npy(dir.path() / "empty.npy", io::NpyArray::from_f32({0, kL}, {}));
  expect_bank_error(dir.path() / "empty.npy", ErrorKind::kShape, "N >= 1");
  std::vector<float> w(2 * kL, 0.5f);
  w[kL + 4] = 1.5f;
  io::write_npy(dir.path() / "range.npy", io::NpyArray::from_f32({2, kL}, w));
  expect_bank_error(dir.path() / "range.npy", ErrorKind::kValue, "[1,4]: expected a value in [0, 1], got 1.5");
  w[kL + 4] = std::nanf("");
  io::write_npy(dir.path() / "nan.npy", io::NpyArray::from_f32({2, kL}, w));
  expect_bank_error(dir.path() / "nan.npy", ErrorKind::kValue, "expected a value in [0, 1]");
  EXPECT_THROW(ConfidenceBank::load_npy(dir.path() / "missing.npy"), Error);
}

}  // namespace
}  // namespace robustcap::synth
