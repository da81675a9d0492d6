// The per-frame step allocates nothing after construction (every operator new on this thread is
// counted, tests/support/alloc_counter.h).
#include <gtest/gtest.h>

#include "fusion/reference_support.h"
#include "robustcap/fusion/estimator.h"
#include "support/alloc_counter.h"
// The one file of fusion_tests that defines the counting operator new replacements.
#include "support/alloc_counter_replacement.h"

namespace robustcap::fusion {
namespace {

TEST(EstimatorAllocation, StepAllocatesNothingOnAnyBranch) {
  const MethodWeights weights = MethodWeights::load(testing::reference_dir() / "weights.pt");
  const body::BodyModel body = body::BodyModel::load_smpl_npz(testing::reference_body_path());
  for (bool live : {false, true}) {
    EstimatorOptions options = live ? EstimatorOptions::live_values() : EstimatorOptions{};
    options.use_reprojection = true;  // exercise every step, including the optional one
    for (const auto& name : testing::reference_sequences()) {
      const testing::ReferenceSequence seq(name);
      Estimator est(weights, body, options);
      est.set_gravity(seq.gravity);
      SensorFrame f;
      FrameOptions fo;
      Estimate e;
      long total = 0;
      for (int t = 0; t < seq.frames; ++t) {
        seq.frame(t, f, fo);
        test::AllocationCounter good;
        const Status st = est.step(f, fo, e);
        total += good.allocations();
        ASSERT_TRUE(st.ok()) << st.message();
        // A rejected frame must not allocate either (its message lives in the Status).
        SensorFrame bad = f;
        bad.kp2d[0][2] = 2.0f;
        test::AllocationCounter rejected_counter;
        const Status rejected = est.step(bad, fo, e);
        total += rejected_counter.allocations();
        ASSERT_FALSE(rejected.ok());
      }
      EXPECT_EQ(total, 0) << name << (live ? " live" : "");
    }
  }
}

TEST(EstimatorAllocation, CounterSeesAllocations) {
  // Guards the test above against a counter that never counts.
  test::AllocationCounter counter;
  auto* p = new std::vector<int>(10);
  delete p;
  EXPECT_GE(counter.allocations(), 1);
}

}  // namespace
}  // namespace robustcap::fusion
