// The pose prior (refine/pose_prior.h): SMPLify-layout pickles of every kind the wild holds load to
// the same arrays; the merged mixture value is the spec's expression; EM recovers a known mixture;
// bad files are refused by name.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include <Eigen/Dense>

#include "robustcap/base/error.h"
#include "robustcap/io/numpy_pickle.h"
#include "robustcap/refine/pose_prior.h"

namespace robustcap::refine {
namespace {

namespace fs = std::filesystem;
const fs::path kData = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "refine";

TEST(PosePrior, EveryPickleLayoutLoadsTheSameArraysAsTheNpz) {
  const io::NpzFile expected = io::read_npz(kData / "gmm.npz");
  for (const char* name : {"gmm_py2.pkl", "gmm_py3_p2.pkl", "gmm_p4.pkl", "gmm_p5.pkl"}) {
    SCOPED_TRACE(name);
    const io::NpzFile got = io::read_numpy_pickle(kData / name);
    for (const char* key : {"means", "covars", "weights"}) {
      const auto& a = got.at(key);
      const auto& b = expected.at(key);
      EXPECT_EQ(a.shape, b.shape) << key;
      EXPECT_EQ(a.to_f64(), b.to_f64()) << key;  // bit for bit, Fortran order and big-endian included
    }
    const PosePrior prior = load_pose_prior(kData / name);
    EXPECT_EQ(prior.components(), 2);
  }
  EXPECT_EQ(io::read_numpy_pickle(kData / "gmm_p4.pkl").at("note").to_strings(), std::vector<std::string>{"synthetic"});
}

TEST(PosePrior, MergedValueIsTheSpecsExpression) {
  const io::NpzFile arrays = io::read_npz(kData / "gmm.npz");
  const PosePrior prior = pose_prior_from_arrays(arrays);
  const auto means = arrays.at("means").to_f64();
  const auto covars = arrays.at("covars").to_f64();
  const auto weights = arrays.at("weights").to_f64();
  using MatD = Eigen::Matrix<double, kPriorDims, kPriorDims, Eigen::RowMajor>;
  using VecD = Eigen::Matrix<double, kPriorDims, 1>;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0, 0.4);
  std::vector<double> sqrt_det(2);
  for (int m = 0; m < 2; ++m) sqrt_det[static_cast<std::size_t>(m)] = std::sqrt(Eigen::Map<const MatD>(covars.data() + m * kPriorDims * kPriorDims).determinant());
  const double min_sqrt_det = std::min(sqrt_det[0], sqrt_det[1]);
  for (int trial = 0; trial < 5; ++trial) {
    VecD theta;
    for (auto& v : theta) v = normal(rng);
    double best = 1e300;
    int best_m = -1;
    for (int m = 0; m < 2; ++m) {
      const MatD sigma = Eigen::Map<const MatD>(covars.data() + m * kPriorDims * kPriorDims);
      const VecD d = theta - Eigen::Map<const VecD>(means.data() + m * kPriorDims);
      const double w_tilde = weights[static_cast<std::size_t>(m)] /
                             (std::pow(2 * M_PI, kPriorDims / 2.0) * sqrt_det[static_cast<std::size_t>(m)] / min_sqrt_det);
      const double v = 0.5 * d.dot(sigma.inverse() * d) - std::log(w_tilde);
      if (v < best) best = v, best_m = m;
    }
    double value = 0;
    EXPECT_EQ(prior.best_component(theta.data(), &value), best_m);
    EXPECT_NEAR(value, best, 1e-6 * std::abs(best));
  }
}

TEST(PosePrior, EmRecoversAKnownMixture) {
  // Two well-separated 69-D Gaussians with diagonal covariances, 70% / 30%.
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal(0, 1);
  const int n = 6000;
  std::vector<double> samples(static_cast<std::size_t>(n) * kPriorDims);
  for (int i = 0; i < n; ++i) {
    const bool second = i % 10 >= 7;
    for (int k = 0; k < kPriorDims; ++k) {
      const double mean = second ? (k % 2 ? 0.8 : -0.8) : 0.0;
      const double sd = second ? 0.1 : 0.2 + 0.002 * k;
      samples[static_cast<std::size_t>(i) * kPriorDims + static_cast<std::size_t>(k)] = mean + sd * normal(rng);
    }
  }
  PriorFitOptions options;
  options.components = 2;
  PriorFitReport report;
  const PosePrior prior = fit_pose_prior(samples, options, &report);
  EXPECT_EQ(report.samples, n);
  const int second = prior.mean(0)[1] > 0.4 ? 0 : 1;
  EXPECT_NEAR(prior.weights()[static_cast<std::size_t>(second)], 0.3, 0.01);
  for (int k = 0; k < kPriorDims; ++k) {
    EXPECT_NEAR(prior.mean(second)[k], k % 2 ? 0.8 : -0.8, 0.02) << k;
    EXPECT_NEAR(prior.mean(1 - second)[k], 0.0, 0.02) << k;
    const double var = prior.covariances()[static_cast<std::size_t>((1 - second) * kPriorDims * kPriorDims + k * kPriorDims + k)];
    const double sd = 0.2 + 0.002 * k;
    EXPECT_NEAR(var, sd * sd + options.regularization, 0.12 * sd * sd) << k;
  }
  // Same seed, same prior.
  const PosePrior again = fit_pose_prior(samples, options);
  EXPECT_TRUE(std::equal(prior.means().begin(), prior.means().end(), again.means().begin()));
}

fs::path write_bytes(const std::string& name, const std::string& bytes) {
  const fs::path path = fs::temp_directory_path() / ("robustcap_prior_" + name);
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

TEST(PosePrior, RefusesBadFilesByName) {
  // A pickle that would call os.system: refused, naming the global, nothing runs.
  const auto evil = write_bytes("evil.pkl", std::string("\x80\x02" "cos\nsystem\n" "X\x02\x00\x00\x00" "ls" "\x85" "R.", 23));
  try {
    load_pose_prior(evil);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("os.system"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("evil.pkl"), std::string::npos) << e.what();
  }
  // Not a prior at all.
  EXPECT_THROW(load_pose_prior(write_bytes("text.npz", "hello")), Error);
  // Right file kind, wrong shapes: 68 dimensions.
  io::NpzFile wrong("wrong.npz");
  wrong.set("weights", io::NpyArray::scalar_f64(1.0));
  EXPECT_THROW(pose_prior_from_arrays(wrong), Error);
  std::vector<double> means(68, 0.0), covars(68 * 68, 0.0), weights{1.0};
  EXPECT_THROW(PosePrior(means, covars, weights, "x"), Error);
  // A covariance that is not positive definite.
  std::vector<double> m69(kPriorDims, 0.0), c69(kPriorDims * kPriorDims, 0.0);
  try {
    PosePrior(m69, c69, weights, "singular.npz");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("singular.npz: covars[0] is not positive definite"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace robustcap::refine
