// The Gaussian-mixture pose prior (include/robustcap/refine/pose_prior.h): evaluation tables,
// files, and an EM fit.
#include "robustcap/refine/pose_prior.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "robustcap/base/error.h"
#include "robustcap/io/numpy_pickle.h"

namespace robustcap::refine {

namespace {

constexpr int D = kPriorDims;
using MatD = Eigen::Matrix<double, D, D, Eigen::RowMajor>;
using VecD = Eigen::Matrix<double, D, 1>;
using Samples = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, D, Eigen::RowMajor>>;

double log_det_from_cholesky(const Eigen::LLT<MatD>& llt) {
  return 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
}

}  // namespace

PosePrior::PosePrior(std::vector<double> means, std::vector<double> covariances, std::vector<double> weights,
                     std::string source)
    : means_(std::move(means)), covariances_(std::move(covariances)), weights_(std::move(weights)), source_(std::move(source)) {
  const std::size_t m = weights_.size();
  if (m == 0) throw Error(ErrorKind::kShape, source_ + ": the pose prior has no components (weights is empty)");
  if (means_.size() != m * D) {
    throw Error(ErrorKind::kShape, source_ + ": means holds " + std::to_string(means_.size()) + " values, expected " +
                                       std::to_string(m) + " x 69 for " + std::to_string(m) + " components");
  }
  if (covariances_.size() != m * D * D) {
    throw Error(ErrorKind::kShape, source_ + ": covars holds " + std::to_string(covariances_.size()) + " values, expected " +
                                       std::to_string(m) + " x 69 x 69");
  }
  double total = 0;
  for (std::size_t k = 0; k < m; ++k) {
    if (!(weights_[k] > 0) || !std::isfinite(weights_[k])) {
      throw Error(ErrorKind::kValue, source_ + ": weights[" + std::to_string(k) + "] is " + std::to_string(weights_[k]) +
                                         ", expected a positive number");
    }
    total += weights_[k];
  }
  for (auto& w : weights_) w /= total;
  factors_.assign(m * D * D, 0.0);
  constants_.assign(m, 0.0);
  std::vector<double> half_log_det(m);
  for (std::size_t k = 0; k < m; ++k) {
    const MatD sigma = Eigen::Map<const MatD>(covariances_.data() + k * D * D);
    if (!sigma.allFinite() || (sigma - sigma.transpose()).cwiseAbs().maxCoeff() > 1e-6 * (1 + sigma.cwiseAbs().maxCoeff())) {
      throw Error(ErrorKind::kValue, source_ + ": covars[" + std::to_string(k) + "] is not a finite symmetric matrix");
    }
    const Eigen::LLT<MatD> llt(0.5 * (sigma + sigma.transpose()));
    if (llt.info() != Eigen::Success) {
      throw Error(ErrorKind::kValue, source_ + ": covars[" + std::to_string(k) + "] is not positive definite");
    }
    const MatD L = llt.matrixL();
    Eigen::Map<MatD>(factors_.data() + k * D * D) = L.triangularView<Eigen::Lower>().solve(MatD::Identity());
    half_log_det[k] = 0.5 * log_det_from_cholesky(llt);
  }
  const double min_half_log_det = *std::min_element(half_log_det.begin(), half_log_det.end());
  for (std::size_t k = 0; k < m; ++k) {
    constants_[k] = -std::log(weights_[k]) + 0.5 * D * std::log(2 * std::numbers::pi) + half_log_det[k] - min_half_log_det;
  }
}

int PosePrior::best_component(const double* theta, double* value) const noexcept {
  const Eigen::Map<const VecD> x(theta);
  int best = 0;
  double best_value = std::numeric_limits<double>::infinity();
  for (int m = 0; m < components(); ++m) {
    const Eigen::Map<const MatD> U(precision_factor(m));
    const VecD r = U.triangularView<Eigen::Lower>() * (x - Eigen::Map<const VecD>(mean(m)));
    const double v = 0.5 * r.squaredNorm() + merged_constant(m);
    if (v < best_value) {
      best_value = v;
      best = m;
    }
  }
  if (value) *value = best_value;
  return best;
}

io::NpzFile PosePrior::to_npz(const std::string& source) const {
  io::NpzFile npz(source);
  const auto m = static_cast<std::int64_t>(weights_.size());
  npz.set("means", io::NpyArray::from_f64({m, D}, means_));
  npz.set("covars", io::NpyArray::from_f64({m, D, D}, covariances_));
  npz.set("weights", io::NpyArray::from_f64({m}, weights_));
  return npz;
}

PosePrior pose_prior_from_arrays(const io::NpzFile& arrays) {
  for (const char* key : {"means", "covars", "weights"}) {
    if (!arrays.contains(key))
      throw Error(ErrorKind::kMissing, arrays.source() + ": not a pose prior: no array '" + key +
                                           "' (expected means [M,69], covars [M,69,69], weights [M])");
  }
  const auto& weights = arrays.at_shape("weights", {-1});
  const std::int64_t m = weights.shape[0];
  const auto& means = arrays.at_shape("means", {m, D});
  const auto& covars = arrays.at_shape("covars", {m, D, D});
  return PosePrior(means.to_f64("means"), covars.to_f64("covars"), weights.to_f64("weights"), arrays.source());
}

PosePrior load_pose_prior(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorKind::kIo, path.string() + ": cannot open the pose prior");
  char magic[2] = {0, 0};
  in.read(magic, 2);
  if (magic[0] == 'P' && magic[1] == 'K') return pose_prior_from_arrays(io::read_npz(path));
  if (static_cast<unsigned char>(magic[0]) == 0x80 || magic[0] == '(' || magic[0] == '}') {
    return pose_prior_from_arrays(io::read_numpy_pickle(path));
  }
  throw Error(ErrorKind::kFormat, path.string() +
                                      ": expected a pose prior as .npz (a zip archive) or a pickle (SMPLify's "
                                      "gmm_08.pkl layout), got neither");
}

void PriorFitOptions::validate() const {
  if (components < 1) throw Error(ErrorKind::kValue, "prior fit: components must be at least 1, got " + std::to_string(components));
  if (max_iterations < 1) throw Error(ErrorKind::kValue, "prior fit: max_iterations must be at least 1");
  if (!(tolerance >= 0)) throw Error(ErrorKind::kValue, "prior fit: tolerance must be >= 0");
  if (!(regularization > 0)) throw Error(ErrorKind::kValue, "prior fit: regularization must be > 0");
}

PosePrior fit_pose_prior(std::span<const double> samples, const PriorFitOptions& options, PriorFitReport* report,
                         const std::function<void(int, int, double)>& progress) {
  options.validate();
  if (samples.size() % D != 0) throw Error(ErrorKind::kShape, "prior fit: samples are not rows of 69 values");
  const Eigen::Index n = static_cast<Eigen::Index>(samples.size() / D);
  const int M = options.components;
  if (n < 10 * M) {
    throw Error(ErrorKind::kValue, "prior fit: " + std::to_string(n) + " samples for " + std::to_string(M) +
                                       " components, expected at least " + std::to_string(10 * M));
  }
  const Samples X(samples.data(), n, D);

  // k-means++ seeds, then Lloyd steps: the hard assignment the EM starts from.
  std::mt19937_64 rng(options.seed);
  Eigen::MatrixXd centres(M, D);
  centres.row(0) = X.row(std::uniform_int_distribution<Eigen::Index>(0, n - 1)(rng));
  Eigen::VectorXd nearest = (X.rowwise() - centres.row(0)).rowwise().squaredNorm();
  for (int m = 1; m < M; ++m) {
    std::discrete_distribution<Eigen::Index> pick(nearest.data(), nearest.data() + n);
    centres.row(m) = X.row(pick(rng));
    nearest = nearest.cwiseMin((X.rowwise() - centres.row(m)).rowwise().squaredNorm());
  }
  std::vector<int> label(static_cast<std::size_t>(n), 0);
  for (int step = 0; step < 10; ++step) {
    for (Eigen::Index i = 0; i < n; ++i) {
      Eigen::Index best = 0;
      (centres.rowwise() - X.row(i)).rowwise().squaredNorm().minCoeff(&best);
      label[static_cast<std::size_t>(i)] = static_cast<int>(best);
    }
    Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(M, D);
    Eigen::VectorXd counts = Eigen::VectorXd::Zero(M);
    for (Eigen::Index i = 0; i < n; ++i) {
      sums.row(label[static_cast<std::size_t>(i)]) += X.row(i);
      counts(label[static_cast<std::size_t>(i)]) += 1;
    }
    for (int m = 0; m < M; ++m) {
      if (counts(m) > 0) centres.row(m) = sums.row(m) / counts(m);
    }
  }

  // Responsibilities from the hard labels, then EM.
  Eigen::MatrixXd resp = Eigen::MatrixXd::Zero(n, M);
  for (Eigen::Index i = 0; i < n; ++i) resp(i, label[static_cast<std::size_t>(i)]) = 1.0;
  std::vector<double> means(static_cast<std::size_t>(M) * D), covars(static_cast<std::size_t>(M) * D * D),
      weights(static_cast<std::size_t>(M));
  Eigen::MatrixXd log_p(n, M);
  double previous = -std::numeric_limits<double>::infinity(), mean_ll = previous;
  int iteration = 0;
  for (; iteration < options.max_iterations; ++iteration) {
    // M step.
    for (int m = 0; m < M; ++m) {
      const double nk = std::max(resp.col(m).sum(), 1e-9);
      weights[static_cast<std::size_t>(m)] = nk / static_cast<double>(n);
      const Eigen::RowVectorXd mu = (resp.col(m).transpose() * X) / nk;
      const Eigen::MatrixXd centred = X.rowwise() - mu;
      MatD sigma = (centred.transpose() * resp.col(m).asDiagonal() * centred) / nk;
      sigma.diagonal().array() += options.regularization;
      Eigen::Map<VecD>(means.data() + static_cast<std::size_t>(m) * D) = mu.transpose();
      Eigen::Map<MatD>(covars.data() + static_cast<std::size_t>(m) * D * D) = 0.5 * (sigma + sigma.transpose());
    }
    // E step: log w_m + log N(x | μ_m, Σ_m), normalised per sample with log-sum-exp.
    for (int m = 0; m < M; ++m) {
      const Eigen::LLT<MatD> llt(Eigen::Map<const MatD>(covars.data() + static_cast<std::size_t>(m) * D * D));
      const Eigen::RowVectorXd mu = Eigen::Map<const VecD>(means.data() + static_cast<std::size_t>(m) * D).transpose();
      Eigen::MatrixXd centred_t = (X.rowwise() - mu).transpose();  // D x n
      llt.matrixL().solveInPlace(centred_t);
      log_p.col(m) = (-0.5 * centred_t.colwise().squaredNorm()).transpose().array() +
                     (std::log(weights[static_cast<std::size_t>(m)]) - 0.5 * log_det_from_cholesky(llt) -
                      0.5 * D * std::log(2 * std::numbers::pi));
    }
    const Eigen::VectorXd top = log_p.rowwise().maxCoeff();
    const Eigen::VectorXd log_sum = top.array() + (log_p.colwise() - top).array().exp().rowwise().sum().log();
    resp = (log_p.colwise() - log_sum).array().exp();
    mean_ll = log_sum.mean();
    if (progress) progress(iteration + 1, options.max_iterations, mean_ll);
    if (mean_ll - previous < options.tolerance) {
      ++iteration;
      break;
    }
    previous = mean_ll;
  }
  if (report) {
    report->samples = static_cast<int>(n);
    report->iterations = iteration;
    report->log_likelihood = mean_ll;
  }
  return PosePrior(std::move(means), std::move(covars), std::move(weights), "fitted prior");
}

}  // namespace robustcap::refine
