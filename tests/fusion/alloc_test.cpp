// The per-frame step allocates nothing after construction: every global operator new in this test
// binary is counted while a window is open.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "fusion/reference_support.h"
#include "robustcap/fusion/estimator.h"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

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
        g_allocations = 0;
        g_counting = true;
        const Status st = est.step(f, fo, e);
        g_counting = false;
        ASSERT_TRUE(st.ok()) << st.message();
        total += g_allocations;
        // A rejected frame must not allocate either (its message lives in the Status).
        SensorFrame bad = f;
        bad.kp2d[0][2] = 2.0f;
        g_allocations = 0;
        g_counting = true;
        const Status rejected = est.step(bad, fo, e);
        g_counting = false;
        ASSERT_FALSE(rejected.ok());
        total += g_allocations;
      }
      EXPECT_EQ(total, 0) << name << (live ? " live" : "");
    }
  }
}

TEST(EstimatorAllocation, CounterWorks) {
  // Guards the test above against a counter that never counts.
  g_allocations = 0;
  g_counting = true;
  auto* p = new std::vector<int>(10);
  g_counting = false;
  delete p;
  EXPECT_GE(g_allocations.load(), 1);
}

}  // namespace
}  // namespace robustcap::fusion
