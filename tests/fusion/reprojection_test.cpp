// The reprojection step (spec 5.4 step 18, off by default and so absent from the authors' vectors)
// against the reference set's independent NumPy implementation run with it on
// (tests/fixtures/make_reproj_reference.py).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "fusion/reference_support.h"
#include "robustcap/fusion/estimator.h"

namespace robustcap::fusion {
namespace {

TEST(EstimatorReprojection, MatchesNumpyReference) {
  const MethodWeights weights = MethodWeights::load(testing::reference_dir() / "weights.pt");
  const body::BodyModel body = body::BodyModel::load_smpl_npz(testing::reference_body_path());
  const io::NpzFile expected = io::read_npz(testing::data_dir() / "fusion" / "reproj_numpy.npz");
  EstimatorOptions options;
  options.use_reprojection = true;
  for (const std::string name : {"seq_a_first_frame", "seq_c_long_occlusion"}) {
    SCOPED_TRACE(name);
    const testing::ReferenceSequence seq(name);
    const auto tran = expected.at(name + "_tran").to_f32();
    const auto pose = expected.at(name + "_pose").to_f32();
    const auto reproj = expected.at(name + "_reproj").to_i64();
    Estimator est(weights, body, options);
    est.set_gravity(seq.gravity);
    SensorFrame f;
    FrameOptions fo;
    Estimate e;
    double worst_tran = 0, worst_pose = 0, worst_shift = 0;
    for (int t = 0; t < seq.frames; ++t) {
      seq.frame(t, f, fo);
      ASSERT_TRUE(est.step(f, fo, e).ok());
      ASSERT_EQ(e.branches.reproj, reproj[t] != 0) << "frame " << t;
      for (int d = 0; d < 3; ++d) {
        const double err = std::abs(e.p_camera_root[d] - tran[t * 3 + d]);
        worst_tran = std::max(worst_tran, err);
        ASSERT_LE(err, 1e-4) << "frame " << t;
      }
      worst_shift = std::max(worst_shift, double((e.root_after_reprojection - e.root_after_override).norm()));
      for (int k = 0; k < 24 * 9; ++k) {
        const double err = std::abs(e.local_rotations[k / 9](k % 9 / 3, k % 3) - pose[t * 216 + k]);
        worst_pose = std::max(worst_pose, err);
        ASSERT_LE(err, 1e-5) << "frame " << t;
      }
    }
    // The step must actually move the root for this comparison to mean anything.
    EXPECT_GT(worst_shift, 1e-2);
    std::printf("[worst reproj %s] tran=%.1e pose=%.1e (largest reprojection shift %.3f m)\n", name.c_str(),
                worst_tran, worst_pose, worst_shift);
  }
}

}  // namespace
}  // namespace robustcap::fusion
