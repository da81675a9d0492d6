// step() and set_state_from_init_net() allocate nothing, counted by replacing operator new in this
// executable (the one place that includes the replacement).
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "robustcap/nn/block_shape.h"
#include "robustcap/nn/kernel_path.h"
#include "robustcap/nn/precision.h"
#include "robustcap/nn/recurrent_net.h"
#include "support/alloc_counter.h"
#include "support/alloc_counter_replacement.h"

namespace robustcap::nn {
namespace {

// Keeps the compiler from eliding a new/delete pair whose pointer does not escape.
void* volatile g_sink = nullptr;

TEST(AllocCounter, CountsAllocationsOfThisThread) {
  test::AllocationCounter counter;
  auto* p = new int(7);
  g_sink = p;
  delete p;
  std::vector<float> v(100);
  g_sink = v.data();
  EXPECT_EQ(counter.allocations(), 2);
  EXPECT_EQ(counter.deallocations(), 1);
}

class AllocCounterPrecision : public ::testing::TestWithParam<Precision> {};

TEST_P(AllocCounterPrecision, StepStepBatchAndInitNetAllocateNothing) {
  const BlockShape shape{37, 45, 11, 2, {69, 24, 40}};
  const RecurrentNet net =
      RecurrentNet::from_tensors(random_block_tensors(shape, "net", 5), "net").with_precision(GetParam());
  RecurrentState state(net);
  std::vector<float> in(net.input_size(), 0.25f);
  std::vector<float> out(net.output_size());
  std::vector<float> joints(net.init_input_size(), -0.5f);
  step(net, state, in, out);  // the first call may initialise the kernel choice
  // step_batch over more streams than one pass takes.
  std::vector<RecurrentState> batch(kMaxStepBatch + 2, RecurrentState(net));
  std::vector<RecurrentState*> batch_states;
  for (auto& s : batch) batch_states.push_back(&s);
  std::vector<float> batch_in(batch.size() * net.input_size(), 0.5f), batch_out(batch.size() * net.output_size());

  for (KernelPath path : all_kernel_paths()) {
    if (!kernel_path_supported(path)) continue;
    const KernelPath before = active_kernel_path();
    set_kernel_path(path);
    test::AllocationCounter counter;
    for (int t = 0; t < 200; ++t) {
      in[t % in.size()] = 0.01f * static_cast<float>(t);
      step(net, state, in, out);
      if (t % 50 == 25) set_state_from_init_net(net, state, joints);
      step_batch(net, batch_states, batch_in, batch_out);
    }
    state.reset();
    const auto allocations = counter.allocations();
    set_kernel_path(before);
    EXPECT_EQ(allocations, 0) << to_string(path);
  }
}

INSTANTIATE_TEST_SUITE_P(Precisions, AllocCounterPrecision,
                         ::testing::Values(Precision::kFp32, Precision::kBf16, Precision::kInt8),
                         [](const auto& info) { return std::string(to_string(info.param)); });

}  // namespace
}  // namespace robustcap::nn
