// End-to-end: `robustcap eval --dataset` on test sets in the authors' own layout (the keys, nesting
// and shapes their preprocess.py writes; tests/fixtures/make_authors_testsets.py). The expected
// figures were computed in NumPy with their evaluate.py's conversion and formulas, by an estimator
// written from the spec (tests/fixtures/online_reference.py), with nothing from the C++. Per
// (sequence, view): MPJPE, PA-MPJPE and PVE within 0.01 mm, the translation error within 0.01 cm,
// the names and their order (which entries the exclusions drop), the means; and, for every wrong rule
// the fixture records (the other first-frame rule, the transposed camera rotation, 3DPW's pixels
// taken as normalised), that the C++ figures lie far outside those tolerances from what it gives.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_runner.h"
#include "robustcap/io/npy.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

using testing::run_cli_split;
using testing::slurp;
using testing::TestDir;
using Json = nlohmann::json;

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kAuthors = kData / "eval" / "authors";

// How far apart two evaluations of one entry are, in units of each figure's tolerance (the largest).
double change_in_tolerances(const Json& a, const Json& b, double tol_pose_m, double tol_tran_m) {
  double d = 0;
  for (const char* key : {"mpjpe_m", "pa_mpjpe_m", "pve_m"})
    d = std::max(d, std::abs(a[key].get<double>() - b[key].get<double>()) / tol_pose_m);
  if (!b["translation_error_m"].is_null()) {
    for (const char* align : {"none", "last"})
      d = std::max(d, std::abs(a["translation_error_m"][align].get<double>() - b["translation_error_m"][align].get<double>()) /
                          tol_tran_m);
  }
  return d;
}

class EvalAuthorsLayout : public ::testing::Test {
 protected:
  // The stand-in J_regressor_h36m, as the .npy that --regressor reads.
  fs::path regressor() {
    const fs::path npy = dir_ / "regressor_h36m_synth.npy";
    if (!fs::exists(npy)) io::write_npy(npy, io::read_npz(kAuthors / "regressor_h36m_synth.npz").at("J_regressor_h36m"));
    return npy;
  }

  testing::SplitResult eval(const std::string& dataset, const fs::path& data, const fs::path& json) {
    return run_cli_split("eval --dataset " + dataset + " --data " + data.string() + " --weights " +
                             (kData / "reference" / "w64" / "weights.pt").string() + " --body " +
                             (kData / "reference" / "smpl_synth.npz").string() + " --regressor " + regressor().string() +
                             " --json " + json.string(),
                         dir_);
  }

  // Runs the protocol on the fixture of `dataset` and checks every figure against expected.json.
  // Returns the run's JSON.
  Json run_and_compare(const std::string& dataset) {
    const fs::path json = dir_ / (dataset + ".json");
    const auto r = eval(dataset, kAuthors / dataset, json);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    out_ = r.out;
    const Json got = Json::parse(slurp(json));
    const Json want = Json::parse(slurp(kAuthors / dataset / "expected.json"));
    const double tol_pose = want["tolerance_pose_m"].get<double>();
    const double tol_tran = want["tolerance_translation_m"].get<double>();
    EXPECT_LE(tol_pose, 1e-5) << "the issue's tolerance is 0.01 mm";
    EXPECT_LE(tol_tran, 1e-4) << "the issue's tolerance is 0.01 cm";

    std::vector<Json> kept;
    for (const Json& e : want["sequences"])
      if (e["excluded"].is_null()) kept.push_back(e);
    std::vector<std::string> want_names, got_names;
    for (const Json& e : kept) want_names.push_back(e["name"].get<std::string>());
    for (const Json& e : got["sequences"]) got_names.push_back(e["name"].get<std::string>());
    EXPECT_EQ(got_names, want_names) << "the evaluated (sequence, view) entries and their order";
    if (got_names != want_names) return got;

    const std::string headline = want["headline_translation_alignment"].is_null()
                                     ? std::string()
                                     : want["headline_translation_alignment"].get<std::string>();
    for (std::size_t k = 0; k < kept.size(); ++k) {
      const Json& g = got["sequences"][k];
      const Json& w = kept[k];
      SCOPED_TRACE(w["name"].get<std::string>());
      EXPECT_EQ(g["frames"].get<int>(), w["frames"].get<int>());
      EXPECT_EQ(g["keypoints"].get<std::string>(), "h36m14");
      for (const char* key : {"mpjpe_m", "pa_mpjpe_m", "pve_m"}) {
        EXPECT_NEAR(g[key].get<double>(), w[key].get<double>(), tol_pose) << key;
        worst_[key] = std::max(worst_[key], std::abs(g[key].get<double>() - w[key].get<double>()));
      }
      if (w["translation_error_m"].is_null()) {
        EXPECT_TRUE(g["translation_error_m"]["none"].is_null()) << "3DPW: translation not evaluated";
      } else {
        for (const char* align : {"none", "first", "last"}) {
          const double d = g["translation_error_m"][align].get<double>() - w["translation_error_m"][align].get<double>();
          EXPECT_NEAR(d, 0.0, tol_tran) << "translation error, alignment " << align;
          worst_["translation_error_m"] = std::max(worst_["translation_error_m"], std::abs(d));
        }
      }
    }
    // The unweighted means over the evaluated entries (excluded ones left out).
    if (kept.size() > 1) {
      for (const char* key : {"mpjpe_m", "pa_mpjpe_m", "pve_m"})
        EXPECT_NEAR(got["mean"][key].get<double>(), want["mean"][key].get<double>(), tol_pose) << "mean " << key;
      if (!headline.empty()) {
        EXPECT_NEAR(got["mean"]["translation_error_m"][headline].get<double>(),
                    want["mean"]["translation_error_m"][headline].get<double>(), tol_tran);
      }
    }
    // Each wrong rule would have given figures that these tolerances tell apart.
    for (const auto& [label, _] : want["largest_change_if_wrong_in_tolerances"].items()) {
      double largest = 0;
      for (std::size_t k = 0; k < kept.size(); ++k) {
        const Json& wrong = kept[k]["if_wrong"];
        if (wrong.contains(label))  // not every entry records every wrong rule
          largest = std::max(largest, change_in_tolerances(got["sequences"][k], wrong[label], tol_pose, tol_tran));
      }
      EXPECT_GT(largest, 10.0) << "wrong rule '" << label << "' is not told apart from what robustcap computed";
    }
    return got;
  }

  void TearDown() override {
    for (const auto& [key, value] : worst_) std::printf("largest |robustcap - numpy| %s: %.3g m\n", key.c_str(), value);
  }

  TestDir dir_{"robustcap_cli_eval_authors"};
  std::string out_;
  std::map<std::string, double> worst_;
};

TEST_F(EvalAuthorsLayout, AistPerViewConversionFirstTranOnlyAndNotAligned) {
  const Json got = run_and_compare("aist");
  EXPECT_NE(out_.find("authors layout, 2 sequences, 6 (sequence, view) entries"), std::string::npos) << out_;
  EXPECT_NE(out_.find("1 entries excluded: 1 by not_aligned.txt"), std::string::npos) << out_;
  // The view named in not_aligned.txt (cAll -> c02) is left out, its neighbours are not.
  std::vector<std::string> names;
  for (const Json& e : got["sequences"]) names.push_back(e["name"].get<std::string>());
  EXPECT_EQ(std::count(names.begin(), names.end(), "gBR_sBM_c02_d04_mBR0_ch01"), 0);
  EXPECT_EQ(std::count(names.begin(), names.end(), "gBR_sBM_c01_d04_mBR0_ch01"), 1);
  EXPECT_EQ(std::count(names.begin(), names.end(), "gJB_sFM_c02_d09_mJB2_ch10"), 1);
}

// --refine: the same online figures, then a second table of the refined entries (each view's K,
// the bundled prior), in the JSON under "refined" with the same entries in the same order.
TEST_F(EvalAuthorsLayout, RefineAddsTheRefinedEntriesAndKeepsTheOnlineOnes) {
  const fs::path online_json = dir_ / "online.json", refined_json = dir_ / "refined.json";
  ASSERT_EQ(eval("aist", kAuthors / "aist", online_json).exit_code, 0);
  const auto r = run_cli_split("eval --dataset aist --data " + (kAuthors / "aist").string() + " --weights " +
                                   (kData / "reference" / "w64" / "weights.pt").string() + " --body " +
                                   (kData / "reference" / "smpl_synth.npz").string() + " --regressor " + regressor().string() +
                                   " --json " + refined_json.string() + " --refine",
                               dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("after the offline refinement"), std::string::npos) << r.out;
  const Json online = Json::parse(slurp(online_json)), refined = Json::parse(slurp(refined_json));
  ASSERT_EQ(refined["sequences"].size(), online["sequences"].size());
  ASSERT_EQ(refined["refined"]["sequences"].size(), online["sequences"].size());
  bool moved = false;
  for (std::size_t k = 0; k < online["sequences"].size(); ++k) {
    EXPECT_EQ(refined["sequences"][k]["mpjpe_m"], online["sequences"][k]["mpjpe_m"]) << "the online figures are unchanged";
    EXPECT_EQ(refined["refined"]["sequences"][k]["name"].get<std::string>(), online["sequences"][k]["name"].get<std::string>() + " refined");
    const double m = refined["refined"]["sequences"][k]["mpjpe_m"].get<double>();
    EXPECT_TRUE(std::isfinite(m) && m > 0) << m;
    moved = moved || m != online["sequences"][k]["mpjpe_m"].get<double>();
  }
  EXPECT_TRUE(moved) << "the refinement changed no entry";
  // --refine belongs to --dataset.
  const auto alone = run_cli_split("eval " + online_json.string() + " --truth " + online_json.string() + " --refine", dir_);
  EXPECT_EQ(alone.exit_code, 2) << alone.err;
  EXPECT_NE(alone.err.find("--refine needs --dataset"), std::string::npos) << alone.err;
}

// --precision runs the protocol with converted weights: the same entries, figures near the fp32
// ones but not equal; without --dataset it is refused.
TEST_F(EvalAuthorsLayout, PrecisionConvertsTheWeightsOfTheProtocolRun) {
  const fs::path fp32_json = dir_ / "fp32.json", int8_json = dir_ / "int8.json";
  ASSERT_EQ(eval("aist", kAuthors / "aist", fp32_json).exit_code, 0);
  const auto r = run_cli_split("eval --dataset aist --data " + (kAuthors / "aist").string() + " --weights " +
                                   (kData / "reference" / "w64" / "weights.pt").string() + " --body " +
                                   (kData / "reference" / "smpl_synth.npz").string() + " --regressor " + regressor().string() +
                                   " --json " + int8_json.string() + " --precision int8",
                               dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Json fp32 = Json::parse(slurp(fp32_json)), int8 = Json::parse(slurp(int8_json));
  ASSERT_EQ(int8["sequences"].size(), fp32["sequences"].size());
  bool moved = false;
  for (std::size_t k = 0; k < fp32["sequences"].size(); ++k) {
    const double a = fp32["sequences"][k]["mpjpe_m"].get<double>(), b = int8["sequences"][k]["mpjpe_m"].get<double>();
    EXPECT_NEAR(b, a, 0.1 * a) << k;
    moved = moved || a != b;
  }
  EXPECT_TRUE(moved) << "int8 changed no entry";
  const auto alone = run_cli_split("eval " + fp32_json.string() + " --truth " + fp32_json.string() + " --precision int8", dir_);
  EXPECT_EQ(alone.exit_code, 2) << alone.err;
  EXPECT_NE(alone.err.find("--precision needs --dataset"), std::string::npos) << alone.err;
}

TEST_F(EvalAuthorsLayout, TotalCaptureFirstFrameAndExclusionsBySequenceIndex) {
  const Json got = run_and_compare("totalcapture");
  // Their file already dropped sequences 2, 12, 42: all 42 x 2 views are evaluated, including the
  // entries at positions 2 and 12 (sequences 3 and 14), which an exclusion by position would drop.
  EXPECT_EQ(got["sequences"].size(), 84u);
  EXPECT_EQ(out_.find("entries excluded"), std::string::npos) << out_;
  std::vector<std::string> names;
  for (const Json& e : got["sequences"]) names.push_back(e["name"].get<std::string>());
  for (const char* name : {"TC_S1_freestyle1_cam1", "TC_S2_acting3_cam2", "TC_S5_walking2_cam1"})
    EXPECT_EQ(std::count(names.begin(), names.end(), name), 1) << name;
}

TEST_F(EvalAuthorsLayout, ThreeDpwCameraFrameEntriesPerPerson) {
  const Json got = run_and_compare("3dpw");
  ASSERT_EQ(got["sequences"].size(), 2u);
  EXPECT_EQ(got["sequences"][0]["name"].get<std::string>(), "downtown_walking_00_0");
  EXPECT_EQ(got["sequences"][1]["name"].get<std::string>(), "downtown_walking_00_1");
  EXPECT_NE(out_.find("gravity per frame, flat floor off"), std::string::npos) << out_;
}

TEST_F(EvalAuthorsLayout, ThreeDpwOccReadsTestOccAndSkipsAPersonWithoutKeypoints) {
  const Json got = run_and_compare("3dpw-occ");
  ASSERT_EQ(got["sequences"].size(), 1u);
  EXPECT_NE(out_.find("test_occ.pt: authors layout"), std::string::npos) << out_;
  EXPECT_NE(out_.find("1 entries excluded: 1 by no keypoints"), std::string::npos) << out_;
}

TEST_F(EvalAuthorsLayout, MalformedAuthorsFilesAreNamed) {
  auto expect_error = [&](const std::string& dataset, const fs::path& data, const std::string& needle) {
    const auto r = eval(dataset, data, dir_ / "unused.json");
    EXPECT_EQ(r.exit_code, 2) << dataset << " " << data << "\n" << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  };
  expect_error("totalcapture", kAuthors / "broken" / "tc_count",
               "test.pt: holds 5 TotalCapture sequences, expected the 42 the authors' preprocess.py keeps");
  expect_error("aist", kAuthors / "broken" / "aist_views", "joint2d_mp[0] has 2 views, expected 3 (the views of cam_K)");
  expect_error("aist", kAuthors / "broken" / "aist_frames", "joint2d_mp[0][1] is [3,33,4], expected [4,33,4]");
  expect_error("aist", kAuthors / "3dpw", "holds 'posec' (the authors' 3DPW layout), expected the aist layout");
  expect_error("3dpw", kAuthors / "aist", "cam_K[0] is [3,3,3] (the authors' AIST++/TotalCapture layout");
}

}  // namespace
}  // namespace robustcap
