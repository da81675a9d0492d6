// `robustcap benchmark`: finds the held-out CMU motions by name in a folder tree and the HDM05
// clips in their amc/ + asf/ layout, prints one table per group and the mean, writes the JSON and
// Markdown, and refuses a missing folder with exit code 2.
#include <gtest/gtest.h>

#include <filesystem>
#include <set>
#include <nlohmann/json.hpp>

#include "cli/cli_runner.h"

namespace robustcap::testing {
namespace {

namespace fs = std::filesystem;

const fs::path kCmu = fs::path(ROBUSTCAP_SOURCE_DIR) / "data" / "cmu";
const fs::path kWeights = fs::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt";

class BenchmarkCli : public ::testing::Test {
 protected:
  TestDir dir_{"robustcap_benchmark_cli"};
};

TEST_F(BenchmarkCli, FindsTheClipsAndPrintsATablePerGroup) {
  // A corpus-like tree: two held-out motions in subject folders, one that is not held out, and an
  // HDM05-like amc/ + asf/ pair (CMU's 01_01 under HDM05 names: the skeleton is found by prefix).
  fs::create_directories(dir_ / "cmu" / "02");
  fs::create_directories(dir_ / "cmu" / "131");
  fs::create_directories(dir_ / "cmu" / "05");
  fs::copy_file(kCmu / "02_01.bvh", dir_ / "cmu" / "02" / "02_01.bvh");
  fs::copy_file(kCmu / "131_03.bvh", dir_ / "cmu" / "131" / "131_03.bvh");
  fs::copy_file(kCmu / "05_06.bvh", dir_ / "cmu" / "05" / "05_06.bvh");
  fs::create_directories(dir_ / "hdm" / "amc");
  fs::create_directories(dir_ / "hdm" / "asf");
  fs::copy_file(kCmu / "01.asf", dir_ / "hdm" / "asf" / "HDM_xy.asf");
  fs::copy_file(kCmu / "01_01.amc", dir_ / "hdm" / "amc" / "HDM_xy_jump_001_120.amc");
  const fs::path out = dir_ / "out";
  const SplitResult r = run_cli_split("benchmark --cmu " + (dir_ / "cmu").string() + " --hdm05 " +
                                          (dir_ / "hdm").string() + " --weights " + kWeights.string() +
                                          " --vision none,heavy -o " + out.string(),
                                      dir_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(contains(r.out, "held-out CMU (2 clips)")) << r.out;  // 05_06 is not in the held-out set
  EXPECT_TRUE(contains(r.out, "HDM05 (1 clips)")) << r.out;
  EXPECT_TRUE(contains(r.out, "mean over the groups")) << r.out;
  for (const char* row : {"imu_only", "none", "heavy"}) EXPECT_TRUE(contains(r.out, row)) << row;
  EXPECT_FALSE(contains(r.out, "light")) << r.out;
  const nlohmann::json j = nlohmann::json::parse(slurp(out / "benchmark.json"));
  ASSERT_EQ(j["runs"].size(), 9u);  // 3 clips x (imu_only, none, heavy)
  std::set<std::string> clips;
  for (const auto& run : j["runs"]) clips.insert(run["clip"].get<std::string>());
  EXPECT_EQ(clips, (std::set<std::string>{"02_01", "131_03", "HDM_xy_jump_001_120"}));
  EXPECT_TRUE(contains(slurp(out / "benchmark.md"), "| condition | MPJPE mm |"));
  // The same command again gives the same numbers (fixed seeds).
  const SplitResult again = run_cli_split("benchmark --cmu " + (dir_ / "cmu").string() + " --hdm05 " +
                                              (dir_ / "hdm").string() + " --weights " + kWeights.string() +
                                              " --vision none,heavy -q",
                                          dir_);
  EXPECT_EQ(again.out, r.out);
}

TEST_F(BenchmarkCli, MissingFoldersAndBadPresetsExitTwo) {
  SplitResult r = run_cli_split("benchmark --cmu " + (dir_ / "nowhere").string() + " --weights " + kWeights.string(), dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.err, "nowhere: expected a folder of motion files")) << r.err;
  r = run_cli_split("benchmark --weights " + kWeights.string(), dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.err, "expected --cmu DIR and/or --hdm05 DIR")) << r.err;
  r = run_cli_split("benchmark --cmu " + kCmu.string() + " --vision foggy --weights " + kWeights.string(), dir_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.err, "'foggy'")) << r.err;
}

}  // namespace
}  // namespace robustcap::testing
