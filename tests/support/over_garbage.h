#pragma once
// Constructing a value over memory full of 0xFF bytes (NaN as floats), so that a member its
// constructor leaves unset shows up in a test instead of happening to read as zero. The helpers
// check arrays of Eigen matrices and vectors for exact identity and zero.
#include <cstring>
#include <new>

#include <gtest/gtest.h>

namespace robustcap::test {

template <typename T>
class OverGarbage {
 public:
  OverGarbage() {
    std::memset(storage_, 0xFF, sizeof(storage_));
    value_ = new (storage_) T;
  }
  ~OverGarbage() { value_->~T(); }
  OverGarbage(const OverGarbage&) = delete;
  OverGarbage& operator=(const OverGarbage&) = delete;
  const T& operator*() const { return *value_; }
  const T* operator->() const { return value_; }

 private:
  alignas(T) unsigned char storage_[sizeof(T)];
  T* value_;
};

template <typename Array>
void expect_all_identity(const Array& rotations, const char* what) {
  for (std::size_t i = 0; i < rotations.size(); ++i) {
    EXPECT_TRUE(rotations[i].isIdentity(0.0f)) << what << "[" << i << "]";
  }
}

template <typename Array>
void expect_all_zero(const Array& vectors, const char* what) {
  for (std::size_t i = 0; i < vectors.size(); ++i) EXPECT_TRUE(vectors[i].isZero(0.0f)) << what << "[" << i << "]";
}

}  // namespace robustcap::test
