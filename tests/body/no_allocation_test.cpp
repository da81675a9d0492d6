// The per-frame body calls never allocate: every heap allocation in this binary is counted while a
// flag is up (the style guide's "prove it with a test that counts allocations").
#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "body/synthetic_body.h"
#include "robustcap/body/kinematics.h"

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

namespace robustcap::body {
namespace {

TEST(NoAllocation, KinematicsSkinningAndSites) {
  const BodyModel mesh_body = testing::build_model(testing::make_synthetic_smpl(2));
  const BodyModel default_body = BodyModel::default_body();
  std::array<Mat3f, kNumJoints> local, global, local_back;
  local.fill(math::rotation_x(0.3f));
  std::array<Vec3f, kNumJoints> joints, bone_joints;
  std::array<Vec3f, kNumImus> imus;
  std::array<Vec3f, kNumLandmarks> landmarks;
  std::vector<Vec3f> vertices(mesh_body.rest_vertices().size());

  g_allocations = 0;
  g_counting = true;
  for (const BodyModel* body : {&mesh_body, &default_body}) {
    forward_kinematics(*body, local, Vec3f(1, 2, 3), global, joints);
    forward_kinematics_rotations(local, global);
    inverse_kinematics_rotations(global, local_back);
    bone_forward_kinematics(*body, global, bone_joints);
    imu_positions(*body, global, joints, imus);
    landmark_positions(*body, global, joints, landmarks);
    raw_landmark_positions(*body, global, joints, landmarks);
  }
  skin_vertices(mesh_body, global, joints, vertices);
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);

  // The counter itself works: a vector allocation is seen.
  g_counting = true;
  std::vector<int> probe(100);
  g_counting = false;
  EXPECT_GE(g_allocations.load(), 1);
  EXPECT_EQ(probe.size(), 100u);
}

}  // namespace
}  // namespace robustcap::body
