#pragma once
// Readers for the preprocessed test sets `robustcap eval --dataset` runs on (docs/evaluation.md):
//   * the authors' files exactly as their preprocess.py writes them: a dict of lists with one entry
//     per sequence. AIST++ and TotalCapture hold the motion and the IMUs in the world frame and every
//     camera view inside the entry (cam_K [V,3,3], cam_T [V,4,4] world-to-camera, joint2d_mp per view,
//     MediaPipe-normalised); 3DPW and 3DPW-OCC hold one person in the camera frame (posec, tranc,
//     imu_oric, imu_accc), pixel keypoints and per-frame extrinsics (the camera moves);
//   * robustcap's own flattened layout: one camera-frame entry per (sequence, view).
// The layout is told from the keys and shapes. Every (sequence, view) becomes one TestEntry of
// camera-frame inputs and truth, converted as the authors' evaluate.py does it: with the view's
// R_CW, t_CW: orientations R_CW O, accelerations R_CW a, root orientation R_CW L_0, root
// R_CW p + t_CW, keypoints (pixels) through K^-1 with the confidence as third channel, gravity
// R_CW (0,-1,0).
//
// read_test_set checks every shape and value it will use up front, so a malformed file fails before a
// long run; TestSet::load converts one entry at a time, so memory holds the file and one view.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/eval/dataset.h"
#include "robustcap/math/rotation.h"

namespace robustcap::eval {

enum class TestSetLayout : std::uint8_t {
  kAuthors,    // as the authors' preprocess.py writes it
  kRobustcap,  // robustcap's flattened camera-frame layout
};
std::string_view to_string(TestSetLayout layout) noexcept;  // "authors", "robustcap"

// One (sequence, view) of a test set as listed, before conversion.
struct TestEntryInfo {
  // AIST++: the sequence name with cAll replaced by the view (c01, ...), as not_aligned.txt names it;
  // TotalCapture: <name>_cam<N>; 3DPW: <name>_<person> (their detector's file name); robustcap layout:
  // the entry's `name` (default entry<k>).
  std::string name;
  std::string sequence_name;  // the sequence's `name` in the file
  int sequence = 0;           // position of the sequence in the file's lists
  int sequence_index = 0;     // the sequence's own index (TotalCapture: of the 45, for the exclusions)
  int view = -1;              // camera view within the sequence (0-based), -1 where entries have one
  int frames = 0;
  std::string excluded_by;    // why the protocol skips this entry; empty when it is evaluated
  bool excluded() const noexcept { return !excluded_by.empty(); }
};

// One (sequence, view) converted to the estimator's inputs and the truth, all in the camera frame.
struct TestEntry {
  TestEntryInfo info;
  std::vector<Mat3f> pose;     // frames x 24 true local rotations, joint 0 = root orientation (camera frame)
  std::vector<Vec3f> tran;     // frames true root joint positions, camera frame, m
  std::vector<Vec3f> acc;      // frames x 6 free accelerations, camera frame, m/s^2 (IMU order of spec §1.7)
  std::vector<Mat3f> ori;      // frames x 6 camera_R_bone
  std::vector<float> kp2d;     // frames x 33 x 3: (x, y) on the z = 1 plane (K^-1 applied), confidence
  std::vector<Vec3f> gravity;  // 1 (static camera) or frames (moving camera) unit "down", camera frame
  Mat3f K = Mat3f::Identity(); // the view's intrinsics in pixels (for the refinement's reprojection)
};

class TestSet {
 public:
  TestSetLayout layout() const noexcept;
  const std::string& source() const noexcept;  // the file name, as messages name it
  int num_sequences() const noexcept;
  // Every (sequence, view), in file order: sequence by sequence, views in order.
  const std::vector<TestEntryInfo>& entries() const noexcept;
  // Entry k (k < entries().size(), asserted), converted.
  TestEntry load(std::size_t k) const;

  struct Impl;  // defined in src/eval/test_set.cpp

 private:
  friend TestSet read_test_set(const std::filesystem::path&, Dataset, const std::vector<std::string>&);
  std::shared_ptr<const Impl> impl_;
};

// Reads a test set of `dataset` (torch.save file). `not_aligned` lists the AIST++ (sequence, view)
// names to exclude (the lines of their not_aligned.txt). Throws robustcap::Error naming the file, key
// and entry, with what was expected ("test.pt: cam_K[3] is [8,3], expected [V,3,3] (the authors'
// layout) or [3,3]"), also for a layout of another dataset and for a TotalCapture file whose
// sequence indices cannot be known.
TestSet read_test_set(const std::filesystem::path& test_pt, Dataset dataset,
                      const std::vector<std::string>& not_aligned = {});

}  // namespace robustcap::eval
