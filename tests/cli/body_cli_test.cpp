// `robustcap body` end to end: the built-in and a synthetic SMPL body pass their kinematics check;
// bad input gives one error line and exit code 2.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>

#include "body/synthetic_body.h"

#include "cli_runner.h"

namespace {

namespace fs = std::filesystem;

using robustcap::testing::contains;
using robustcap::testing::run_cli;
using robustcap::testing::TestDir;
using Result = robustcap::testing::CliResult;

class BodyCliTest : public ::testing::Test {
 protected:
  TestDir dir_{"robustcap_body_cli"};
};

TEST_F(BodyCliTest, BuiltInBodyPrintsSkeletonSitesAndPasses) {
  const Result r = run_cli("body");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "left_wrist")) << r.output;
  EXPECT_TRUE(contains(r.output, "height"));
  EXPECT_TRUE(contains(r.output, "left_forearm"));
  EXPECT_TRUE(contains(r.output, "right_foot_index"));
  EXPECT_TRUE(contains(r.output, "zero pose reproduces the rest joints"));
  EXPECT_TRUE(contains(r.output, "\nPASS\n"));
  EXPECT_FALSE(contains(r.output, "FAIL"));
}

TEST_F(BodyCliTest, SyntheticSmplWithBetasPasses) {
  const fs::path path = dir_ / "model.npz";
  robustcap::io::write_npz(path, robustcap::body::testing::make_npz(robustcap::body::testing::make_synthetic_smpl(4)));
  const Result r = run_cli("body --body \"" + path.string() + "\" --betas 0.5,-1,0.25 --seed 9");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "6890 vertices"));
  EXPECT_TRUE(contains(r.output, "vertex 1961"));
  EXPECT_TRUE(contains(r.output, "rigid root motion moves the mesh rigidly"));
  EXPECT_FALSE(contains(r.output, "FAIL")) << r.output;
}

TEST_F(BodyCliTest, BadInputIsOneLineAndExitCode2) {
  Result r = run_cli("body --betas 1,2");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.output, "--betas needs --body")) << r.output;

  robustcap::io::NpzFile npz = robustcap::body::testing::make_npz(robustcap::body::testing::make_synthetic_smpl(4));
  const fs::path good = dir_ / "good.npz";
  robustcap::io::write_npz(good, npz);
  r = run_cli("body --body \"" + good.string() + "\" --betas 1,x");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.output, "item 2 is 'x', expected a number")) << r.output;

  npz.set("J_regressor", robustcap::io::NpyArray::from_f32({24, 100}, std::vector<float>(2400, 0.0f)));
  const fs::path bad = dir_ / "bad.npz";
  robustcap::io::write_npz(bad, npz);
  r = run_cli("body --body \"" + bad.string() + "\"");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(contains(r.output, "J_regressor is [24,100], expected [24,6890]")) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;

  r = run_cli("body --body \"" + (dir_ / "absent.npz").string() + "\"");
  EXPECT_EQ(r.exit_code, 2);
}

TEST_F(BodyCliTest, HelpExplainsEveryOption) {
  const Result r = run_cli("body --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* option : {"--body", "--betas", "--seed"}) EXPECT_TRUE(contains(r.output, option)) << option;
  EXPECT_TRUE(contains(r.output, "exit code"));
}

}  // namespace
