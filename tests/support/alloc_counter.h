#pragma once
// Counting heap allocations around a per-frame call, to prove it allocates nothing.
//
// The count comes from replacements of the global operator new, defined in
// alloc_counter_replacement.h: include that header in exactly one test file of a test executable
// (it defines the replacement operators, which must exist once per program). Other files of the
// same executable include only this header. An executable that lacks the replacement fails to
// link, so a count of zero can never come from a missing counter.
//
//   robustcap::test::AllocationCounter counter;
//   for (...) step(...);
//   EXPECT_EQ(counter.allocations(), 0);
//
// Counts are per thread, so allocations of other threads (a test runner, a thread pool) do not
// disturb a measurement on this one.
#include <cstdint>

namespace robustcap::test {

// Calls of any operator new / new[] (all overloads) made by the calling thread so far.
std::int64_t thread_allocation_count() noexcept;
// Calls of any operator delete / delete[] with a non-null pointer made by the calling thread.
std::int64_t thread_deallocation_count() noexcept;

// Allocations and deallocations on this thread since construction.
class AllocationCounter {
 public:
  AllocationCounter() noexcept : allocations_at_start_(thread_allocation_count()),
                                 deallocations_at_start_(thread_deallocation_count()) {}
  std::int64_t allocations() const noexcept { return thread_allocation_count() - allocations_at_start_; }
  std::int64_t deallocations() const noexcept { return thread_deallocation_count() - deallocations_at_start_; }

 private:
  std::int64_t allocations_at_start_;
  std::int64_t deallocations_at_start_;
};

}  // namespace robustcap::test
