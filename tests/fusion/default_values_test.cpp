// The frame and output structs start from defined values (identity rotations, zero vectors), not
// from whatever was in memory: `std::array<Eigen type, N>{}` would leave them unset. Each struct is
// constructed over memory filled with 0xFF bytes (NaN as floats), so an unset coefficient shows.
#include <gtest/gtest.h>

#include <cstring>
#include <new>

#include "robustcap/fusion/estimator.h"

namespace robustcap {
namespace {

template <typename T>
struct OverGarbage {
  OverGarbage() {
    std::memset(storage, 0xFF, sizeof(storage));
    value = new (storage) T;
  }
  ~OverGarbage() { value->~T(); }
  alignas(T) unsigned char storage[sizeof(T)];
  T* value;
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

TEST(DefaultValues, SensorFrameStartsAtRestWithZeroAcceleration) {
  OverGarbage<fusion::SensorFrame> f;
  expect_all_identity(f.value->R_camera_bone, "R_camera_bone");
  expect_all_zero(f.value->acc_camera, "acc_camera");
  for (const auto& kp : f.value->kp2d) EXPECT_TRUE(kp[0] == 0.0f && kp[1] == 0.0f && kp[2] == 0.0f);
}

TEST(DefaultValues, EstimateStartsAtIdentityAndZero) {
  OverGarbage<fusion::Estimate> e;
  expect_all_identity(e.value->local_rotations, "local_rotations");
  expect_all_zero(e.value->j3dr_i, "j3dr_i");
  expect_all_zero(e.value->j3dc, "j3dc");
  expect_all_zero(e.value->j3dr, "j3dr");
  expect_all_zero(e.value->pfoot, "pfoot");
  expect_all_zero(e.value->m33, "m33");
  expect_all_zero(e.value->jw, "jw");
  expect_all_zero(e.value->upd_rnn4_out, "upd_rnn4_out");
  EXPECT_TRUE(e.value->p_camera_root.isZero(0.0f));
}

}  // namespace
}  // namespace robustcap
