// The live packet and pose structs start from defined values (identity rotations, zero vectors), not
// from whatever was in memory: `std::array<Eigen type, N>{}` would leave them unset. Each struct is
// constructed over memory filled with 0xFF bytes (NaN as floats), so an unset coefficient shows.
#include <gtest/gtest.h>

#include <cstring>
#include <new>

#include "robustcap/live/engine.h"
#include "robustcap/live/packets.h"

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

TEST(LiveDefaultValues, LivePacketAndPoseStartDefined) {
  OverGarbage<live::ImuPacket> packet;
  expect_all_identity(packet.value->camera_R_bone, "camera_R_bone");
  expect_all_zero(packet.value->acc_camera, "acc_camera");
  OverGarbage<live::PoseFrame> pose;
  expect_all_identity(pose.value->local_rotations, "local_rotations");
}

}  // namespace
}  // namespace robustcap
