#pragma once
// Shared helpers of the synth tests.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "robustcap/synth/camera.h"

namespace robustcap::synth::testing {

// A camera 4 m in front of a Y-up world origin, looking along world -Z (x right, y down), 1920x1080.
inline Camera front_camera() {
  Camera camera;
  camera.K = intrinsics_for_image(1920, 1080, 1000.0);
  camera.width_px = 1920;
  camera.height_px = 1080;
  // Camera x = world x, camera y = -world y (down), camera z = -world z: R_CW = diag(1, -1, -1).
  camera.camera_R_world = Vec3f(1.0f, -1.0f, -1.0f).asDiagonal();
  camera.camera_t_world = Vec3f(0.0f, 0.9f, 4.0f);
  return camera;
}

// A unique scratch folder under the build tree's temp dir, removed by the destructor.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& name) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("robustcap_synth_" + name + "_" + info->name() + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() { std::filesystem::remove_all(path_); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace robustcap::synth::testing
