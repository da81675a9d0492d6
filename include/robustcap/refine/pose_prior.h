#pragma once
// The pose prior of the offline refinement (spec §8): a Gaussian mixture over the 69 axis-angle
// components of joints 1-23 (local rotations, radians), evaluated in SMPLify's "merged" form
//   min_m [ ½ (θ − μ_m)ᵀ Σ_m⁻¹ (θ − μ_m) − log w̃_m ],
//   w̃_m = w_m / ((2π)^{69/2} √det Σ_m / min_m' √det Σ_m').
//
// robustcap ships its own mixture, fitted by `robustcap prior fit` on the CMU corpus
// (models/pose_prior.npz); SMPLify's gmm_08.pkl (not redistributable) loads too, for users who
// hold it. Both are the same three arrays: means [M,69], covars [M,69,69], weights [M].
#include <cstdint>
#include <filesystem>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "robustcap/io/npy.h"

namespace robustcap::refine {

inline constexpr int kPriorDims = 69;  // joints 1-23, three axis-angle components each

class PosePrior {
 public:
  // Builds the evaluation tables (Cholesky factors of the precisions, the merged constants).
  // Throws robustcap::Error(kShape/kValue) naming `source` for wrong shapes, non-positive weights
  // or covariances that are not symmetric positive definite.
  PosePrior(std::vector<double> means, std::vector<double> covariances, std::vector<double> weights,
            std::string source);

  int components() const noexcept { return static_cast<int>(weights_.size()); }
  const std::string& source() const noexcept { return source_; }
  std::span<const double> means() const noexcept { return means_; }              // M x 69
  std::span<const double> covariances() const noexcept { return covariances_; }  // M x 69 x 69
  std::span<const double> weights() const noexcept { return weights_; }          // M, summing to 1

  // The component m minimising the merged expression at θ (69 values), and that expression's value.
  int best_component(const double* theta, double* value = nullptr) const noexcept;
  // Lower-triangular U_m = L_m⁻¹ (Σ_m = L_m L_mᵀ, so Σ_m⁻¹ = U_mᵀ U_m), row-major 69 x 69:
  // ½‖U_m (θ − μ_m)‖² is the quadratic part of component m.
  const double* precision_factor(int m) const noexcept { return factors_.data() + static_cast<std::size_t>(m) * kPriorDims * kPriorDims; }
  const double* mean(int m) const noexcept { return means_.data() + static_cast<std::size_t>(m) * kPriorDims; }
  // −log w̃_m.
  double merged_constant(int m) const noexcept { return constants_[static_cast<std::size_t>(m)]; }

  // means, covars, weights as float64 arrays, plus any `extra` provenance entries.
  io::NpzFile to_npz(const std::string& source) const;

 private:
  std::vector<double> means_, covariances_, weights_;
  std::vector<double> factors_, constants_;
  std::string source_;
};

// Reads a prior: an .npz (robustcap's) or a pickle (SMPLify's gmm_08.pkl layout), chosen by the
// file's first bytes. Throws robustcap::Error naming the file.
PosePrior load_pose_prior(const std::filesystem::path& path);
PosePrior pose_prior_from_arrays(const io::NpzFile& arrays);

struct PriorFitOptions {
  int components = 8;          // as SMPLify's gmm_08
  int max_iterations = 200;    // EM iterations
  double tolerance = 1e-6;     // stop when the mean log-likelihood per sample improves by less
  double regularization = 1e-4;  // added to every covariance diagonal (rad²): keeps Σ invertible
  std::uint64_t seed = 1;      // k-means++ initialisation
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

struct PriorFitReport {
  int samples = 0;
  int iterations = 0;
  double log_likelihood = 0;  // mean per sample, nats, at the end
};

// EM for a full-covariance Gaussian mixture over `samples` (N x 69, row-major), initialised with
// k-means++ and a few Lloyd steps. Deterministic for a seed. `progress` (may be empty) gets
// (iteration, max_iterations, mean log-likelihood). Throws kValue for fewer samples than 10 per
// component.
PosePrior fit_pose_prior(std::span<const double> samples, const PriorFitOptions& options, PriorFitReport* report = nullptr,
                         const std::function<void(int, int, double)>& progress = {});

}  // namespace robustcap::refine
