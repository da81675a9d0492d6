// eval::read_test_set and the per-dataset protocol table: the authors' layouts are told apart from
// robustcap's, every (sequence, view) is listed with its name, view, sequence index and exclusion, and
// TestSet::load converts a view the way their evaluate.py does, checked here against the raw tensors
// of the file (read with io::read_torch_file): R_CW O, R_CW a, R_CW L_0, R_CW p + t_CW, K^-1 of the
// pixels, gravity R_CW (0,-1,0). The figures end to end are checked in tests/cli/eval_authors_test.cpp.
#include "robustcap/eval/test_set.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "robustcap/base/error.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::eval {
namespace {

namespace fs = std::filesystem;

const fs::path kAuthors = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "eval" / "authors";

TEST(DatasetProtocol, FirstFrameRuleAndSwitchesPerDataset) {
  EXPECT_EQ(protocol_of(Dataset::kTotalCapture).first_frame_rule, FirstFrameRule::kFirstFrame);
  EXPECT_EQ(protocol_of(Dataset::kAist).first_frame_rule, FirstFrameRule::kFirstTran);
  EXPECT_EQ(protocol_of(Dataset::k3dpw).first_frame_rule, FirstFrameRule::kFirstTran);
  EXPECT_EQ(protocol_of(Dataset::k3dpwOcc).first_frame_rule, FirstFrameRule::kFirstTran);
  EXPECT_EQ(protocol_of(Dataset::kTotalCapture).translation_alignment, TranslationAlignment::kLastFrame);
  EXPECT_EQ(protocol_of(Dataset::kAist).translation_alignment, TranslationAlignment::kNone);
  for (Dataset d : {Dataset::k3dpw, Dataset::k3dpwOcc}) {
    EXPECT_FALSE(protocol_of(d).use_flat_floor);
    EXPECT_TRUE(protocol_of(d).gravity_per_frame);
    EXPECT_FALSE(protocol_of(d).evaluate_translation);
    EXPECT_FALSE(protocol_of(d).normalised_keypoints);
  }
  for (Dataset d : {Dataset::kTotalCapture, Dataset::kAist}) {
    EXPECT_TRUE(protocol_of(d).use_flat_floor);
    EXPECT_FALSE(protocol_of(d).gravity_per_frame);
    EXPECT_TRUE(protocol_of(d).evaluate_translation);
    EXPECT_TRUE(protocol_of(d).normalised_keypoints);
  }
}

TEST(DatasetProtocol, TotalCaptureSequenceIndexFromTheFilesCount) {
  // All 45: the position is the index.
  for (int p = 0; p < 45; ++p) EXPECT_EQ(totalcapture_sequence_index(p, 45), p);
  // The 42 their preprocess.py keeps: 2, 12 and 42 are skipped, so position 2 is sequence 3.
  const std::vector<std::pair<int, int>> kept = {{0, 0}, {1, 1}, {2, 3}, {10, 11}, {11, 13}, {12, 14}, {39, 41}, {40, 43}, {41, 44}};
  for (const auto& [position, index] : kept) EXPECT_EQ(totalcapture_sequence_index(position, 42), index) << position;
  for (int p = 0; p < 42; ++p) EXPECT_FALSE(is_totalcapture_excluded(*totalcapture_sequence_index(p, 42))) << p;
  EXPECT_EQ(totalcapture_sequence_index(0, 5), std::nullopt) << "any other count: unknowable";
  EXPECT_EQ(totalcapture_sequence_index(42, 42), std::nullopt);
  EXPECT_EQ(totalcapture_sequence_index(-1, 45), std::nullopt);
}

TEST(DatasetProtocol, TestSetPath) {
  EXPECT_EQ(test_set_path(kAuthors / "3dpw-occ", Dataset::k3dpwOcc), kAuthors / "3dpw-occ" / "test_occ.pt");
  EXPECT_EQ(test_set_path(kAuthors / "3dpw", Dataset::k3dpwOcc), kAuthors / "3dpw" / "test.pt") << "falls back";
  EXPECT_EQ(test_set_path(kAuthors / "aist", Dataset::kAist), kAuthors / "aist" / "test.pt");
}

// The raw tensor `key`[i] (and [j] when the entry is a list of views) of a torch file.
const io::TorchTensor& raw(const io::PyObjectPtr& root, const std::string& key, std::size_t i, int j = -1) {
  const io::PyObjectPtr& entry = (*root->get(key)->as_list())[i];
  return j < 0 ? *entry->as_tensor() : *(*entry->as_list())[static_cast<std::size_t>(j)]->as_tensor();
}

Mat3f mat(const std::vector<float>& v, std::size_t offset, std::size_t row_stride = 3) {
  Mat3f R;
  for (std::size_t r = 0; r < 3; ++r)
    for (std::size_t c = 0; c < 3; ++c) R(static_cast<int>(r), static_cast<int>(c)) = v[offset + r * row_stride + c];
  return R;
}

TEST(ReadTestSet, AistAuthorsLayoutListsEveryViewAndConvertsItToTheCamera) {
  const fs::path file = kAuthors / "aist" / "test.pt";
  const TestSet set = read_test_set(file, Dataset::kAist, {"gBR_sBM_c02_d04_mBR0_ch01"});
  EXPECT_EQ(set.layout(), TestSetLayout::kAuthors);
  EXPECT_EQ(set.num_sequences(), 2);
  ASSERT_EQ(set.entries().size(), 6u);
  const TestEntryInfo& c02 = set.entries()[1];
  EXPECT_EQ(c02.name, "gBR_sBM_c02_d04_mBR0_ch01");
  EXPECT_EQ(c02.sequence_name, "gBR_sBM_cAll_d04_mBR0_ch01");
  EXPECT_EQ(c02.view, 1);
  EXPECT_EQ(c02.excluded_by, "not_aligned.txt");
  EXPECT_FALSE(set.entries()[0].excluded());
  EXPECT_EQ(set.entries()[4].name, "gJB_sFM_c02_d09_mJB2_ch10");
  EXPECT_EQ(set.entries()[4].sequence, 1);

  // View 2 of sequence 1 against the raw world-frame tensors and that view's cam_T, cam_K.
  const io::PyObjectPtr root = io::read_torch_file(file);
  const std::size_t i = 1;
  const int j = 2;
  const std::size_t jo = static_cast<std::size_t>(j) * 16;
  const TestEntry e = set.load(5);
  ASSERT_EQ(e.info.frames, 40);
  const auto cam_t = raw(root, "cam_T", i).to_f32();
  const Mat3f R_cw = mat(cam_t, jo, 4);
  const Vec3f t_cw(cam_t[jo + 3], cam_t[jo + 7], cam_t[jo + 11]);
  const Mat3f K = mat(raw(root, "cam_K", i).to_f32(), static_cast<std::size_t>(j) * 9);
  const auto ori = raw(root, "imu_ori", i).to_f32();
  const auto acc = raw(root, "imu_acc", i).to_f32();
  const auto tran = raw(root, "tran", i).to_f32();
  const auto pose = raw(root, "pose", i).to_f32();  // [T,72] axis-angle
  const auto kp = raw(root, "joint2d_mp", i, j).to_f32();  // [T,33,4] normalised
  ASSERT_EQ(e.gravity.size(), 1u) << "a static camera: gravity once";
  EXPECT_TRUE(e.gravity[0].isApprox(R_cw * Vec3f(0, -1, 0), 1e-6f));
  for (std::size_t t : {0u, 17u, 39u}) {
    const Vec3f root_aa(pose[t * 72], pose[t * 72 + 1], pose[t * 72 + 2]);
    const Mat3f L0 = Eigen::AngleAxisf(root_aa.norm(), root_aa.normalized()).toRotationMatrix();
    EXPECT_TRUE(e.pose[t * 24].isApprox(R_cw * L0, 1e-5f)) << t;
    EXPECT_TRUE(e.tran[t].isApprox(R_cw * Vec3f(tran[t * 3], tran[t * 3 + 1], tran[t * 3 + 2]) + t_cw, 1e-5f)) << t;
    for (std::size_t s = 0; s < 6; ++s) {
      EXPECT_TRUE(e.ori[t * 6 + s].isApprox(R_cw * mat(ori, (t * 6 + s) * 9), 1e-5f)) << t << " " << s;
      const Vec3f a(acc[(t * 6 + s) * 3], acc[(t * 6 + s) * 3 + 1], acc[(t * 6 + s) * 3 + 2]);
      EXPECT_LT((e.acc[t * 6 + s] - R_cw * a).norm(), 1e-4f * (1 + a.norm())) << t << " " << s;
    }
    for (std::size_t n = 0; n < 33; ++n) {
      // K (x, y, 1) gives back the pixels: MediaPipe's normalised coordinates times 1920 x 1080.
      const float* k2 = &e.kp2d[(t * 33 + n) * 3];
      const Vec3f uv = K * Vec3f(k2[0], k2[1], 1.0f);
      EXPECT_NEAR(uv.x(), kp[(t * 33 + n) * 4] * 1920.0f, 2e-3f);
      EXPECT_NEAR(uv.y(), kp[(t * 33 + n) * 4 + 1] * 1080.0f, 2e-3f);
      EXPECT_FLOAT_EQ(k2[2], kp[(t * 33 + n) * 4 + 3]) << "the confidence is the last channel (visibility)";
    }
  }
  // Another view of the same sequence sees the same motion through another camera.
  const TestEntry other = set.load(3);
  EXPECT_GT((other.tran[0] - e.tran[0]).norm(), 0.5f);
  EXPECT_GT((other.gravity[0] - e.gravity[0]).norm(), 0.05f);
}

TEST(ReadTestSet, TotalCaptureAuthorsFileHoldsTheKept42) {
  const TestSet set = read_test_set(kAuthors / "totalcapture" / "test.pt", Dataset::kTotalCapture);
  EXPECT_EQ(set.layout(), TestSetLayout::kAuthors);
  EXPECT_EQ(set.num_sequences(), 42);
  ASSERT_EQ(set.entries().size(), 84u);
  // Position 2 is sequence 3; nothing in the file is excluded.
  EXPECT_EQ(set.entries()[4].sequence, 2);
  EXPECT_EQ(set.entries()[4].sequence_index, 3);
  EXPECT_EQ(set.entries()[4].name, "TC_S1_freestyle1_cam1");
  EXPECT_EQ(set.entries()[5].name, "TC_S1_freestyle1_cam2");
  for (const TestEntryInfo& info : set.entries()) EXPECT_FALSE(info.excluded()) << info.name;
  // joint2d_mp is one [V,T,33,4] tensor here: view 1 is the second block.
  const io::PyObjectPtr root = io::read_torch_file(kAuthors / "totalcapture" / "test.pt");
  const io::TorchTensor& stacked = raw(root, "joint2d_mp", 0);
  ASSERT_EQ(stacked.shape.size(), 4u);
  const auto kp = stacked.to_f32();
  const TestEntry e = set.load(1);
  const std::size_t T = static_cast<std::size_t>(e.info.frames);
  const Mat3f K = mat(raw(root, "cam_K", 0).to_f32(), 9);
  const Vec3f uv = K * Vec3f(e.kp2d[0], e.kp2d[1], 1.0f);
  EXPECT_NEAR(uv.x(), kp[T * 33 * 4] * 1920.0f, 2e-3f);
  EXPECT_NEAR(uv.y(), kp[T * 33 * 4 + 1] * 1080.0f, 2e-3f);
}

TEST(ReadTestSet, ThreeDpwAuthorsLayoutIsCameraFrameWithGravityPerFrame) {
  const fs::path file = kAuthors / "3dpw" / "test.pt";
  const TestSet set = read_test_set(file, Dataset::k3dpw);
  EXPECT_EQ(set.layout(), TestSetLayout::kAuthors);
  ASSERT_EQ(set.entries().size(), 2u);
  EXPECT_EQ(set.entries()[0].name, "downtown_walking_00_0");
  EXPECT_EQ(set.entries()[1].name, "downtown_walking_00_1");
  const TestEntry e = set.load(1);
  ASSERT_EQ(e.gravity.size(), static_cast<std::size_t>(e.info.frames));
  const io::PyObjectPtr root = io::read_torch_file(file);
  const auto cam_t = raw(root, "cam_T", 1).to_f32();
  const auto tranc = raw(root, "tranc", 1).to_f32();
  const auto kp = raw(root, "joint2d_mp", 1).to_f32();  // pixels
  const Mat3f K = mat(raw(root, "cam_K", 1).to_f32(), 0);
  for (std::size_t t : {0u, 30u}) {
    EXPECT_TRUE(e.gravity[t].isApprox(mat(cam_t, t * 16, 4) * Vec3f(0, -1, 0), 1e-6f)) << t;
    EXPECT_EQ(e.tran[t], Vec3f(tranc[t * 3], tranc[t * 3 + 1], tranc[t * 3 + 2])) << "already in the camera frame";
    const Vec3f uv = K * Vec3f(e.kp2d[t * 99], e.kp2d[t * 99 + 1], 1.0f);
    EXPECT_NEAR(uv.x(), kp[t * 99], 2e-3f) << "pixels as stored, not scaled";
    EXPECT_NEAR(uv.y(), kp[t * 99 + 1], 2e-3f);
  }
  EXPECT_FALSE(e.gravity.front().isApprox(e.gravity.back(), 1e-4f)) << "the camera moves";
}

TEST(ReadTestSet, ThreeDpwOccSkipsAPersonWithoutKeypoints) {
  const TestSet set = read_test_set(kAuthors / "3dpw-occ" / "test_occ.pt", Dataset::k3dpwOcc);
  ASSERT_EQ(set.entries().size(), 2u);
  EXPECT_FALSE(set.entries()[0].excluded());
  EXPECT_EQ(set.entries()[1].name, "courtyard_basketball_00_0");
  EXPECT_EQ(set.entries()[1].excluded_by, "no keypoints (joint2d_mp is None)");
}

TEST(ReadTestSet, RobustcapLayoutStillReads) {
  const fs::path testsets = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "eval" / "testsets";
  const TestSet tc = read_test_set(testsets / "totalcapture" / "test.pt", Dataset::kTotalCapture);
  EXPECT_EQ(tc.layout(), TestSetLayout::kRobustcap);
  ASSERT_EQ(tc.entries().size(), 2u);
  EXPECT_EQ(tc.entries()[1].sequence_index, 2);
  EXPECT_EQ(tc.entries()[1].excluded_by, "TotalCapture sequence 2 (video and motion not aligned)");
  const TestSet aist = read_test_set(testsets / "aist" / "test.pt", Dataset::kAist, {"gBR_sBM_c02_d04_mBR0_ch01"});
  EXPECT_EQ(aist.layout(), TestSetLayout::kRobustcap);
  EXPECT_EQ(aist.entries()[1].excluded_by, "not_aligned.txt");
  EXPECT_EQ(aist.load(0).kp2d.size(), 150u * 33 * 3);
}

}  // namespace
}  // namespace robustcap::eval
