// Body kinematics per call: FK of the 24 joints, the 33 landmarks (mesh and built-in body), and
// skinning of the full 6890-vertex mesh (a synthetic SMPL-sized mesh, never the real file).
//
//   build/bench/bench_kinematics
//
// Floors (2-core x86-64 dev box, -O3, no -march): FK well under 1 us, landmarks under 2 us,
// skinning under 200 us, so body work stays far below the 16.7 ms frame budget at 60 fps.
#include <benchmark/benchmark.h>

#include <array>
#include <random>
#include <vector>

// The synthetic SMPL-sized mesh generator shared with the body tests.
#include "../tests/body/synthetic_body.h"
#include "robustcap/body/kinematics.h"

namespace {

using namespace robustcap;
using body::kNumJoints;
using body::Mat3f;
using body::Vec3f;

std::array<Mat3f, kNumJoints> random_pose(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::array<Mat3f, kNumJoints> pose;
  for (auto& R : pose) R = math::random_rotation<float>({-180, 180}, {-90, 90}, {-180, 180}, rng);
  return pose;
}

const body::BodyModel& mesh_body() {
  static const body::BodyModel model = body::testing::build_model(body::testing::make_synthetic_smpl(1));
  return model;
}

void BM_ForwardKinematics(benchmark::State& state) {
  const body::BodyModel model = body::BodyModel::default_body();
  const auto local = random_pose(1);
  std::array<Mat3f, kNumJoints> global;
  std::array<Vec3f, kNumJoints> joints;
  const Vec3f root(0.1f, 0.9f, 2.0f);
  for (auto _ : state) {
    body::forward_kinematics(model, local, root, global, joints);
    benchmark::DoNotOptimize(joints.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ForwardKinematics);

void BM_LandmarkPositions(benchmark::State& state) {
  const bool with_mesh = state.range(0) != 0;
  const body::BodyModel built_in = body::BodyModel::default_body();
  const body::BodyModel& model = with_mesh ? mesh_body() : built_in;
  const auto local = random_pose(2);
  std::array<Mat3f, kNumJoints> global;
  std::array<Vec3f, kNumJoints> joints;
  body::forward_kinematics(model, local, Vec3f(0.1f, 0.9f, 2.0f), global, joints);
  std::array<Vec3f, body::kNumLandmarks> landmarks;
  for (auto _ : state) {
    body::landmark_positions(model, global, joints, landmarks);
    benchmark::DoNotOptimize(landmarks.data());
    benchmark::ClobberMemory();
  }
  state.SetLabel(with_mesh ? "mesh" : "built-in");
}
BENCHMARK(BM_LandmarkPositions)->Arg(1)->Arg(0)->ArgName("mesh");

void BM_SkinVertices(benchmark::State& state) {
  const body::BodyModel& model = mesh_body();
  const auto local = random_pose(3);
  std::array<Mat3f, kNumJoints> global;
  std::array<Vec3f, kNumJoints> joints;
  body::forward_kinematics(model, local, Vec3f(0.1f, 0.9f, 2.0f), global, joints);
  std::vector<Vec3f> vertices(model.rest_vertices().size());
  for (auto _ : state) {
    body::skin_vertices(model, global, joints, vertices);
    benchmark::DoNotOptimize(vertices.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(vertices.size()));
}
BENCHMARK(BM_SkinVertices);

}  // namespace

BENCHMARK_MAIN();
