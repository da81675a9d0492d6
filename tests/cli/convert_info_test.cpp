// robustcap convert / info end to end: every CMU clip converts; info reports 60 fps and the
// source's duration; bad input exits 2 with one line.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <regex>
#include <string>

#include "cli_runner.h"

namespace {

const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";

using robustcap::testing::run_cli;
using Result = robustcap::testing::CliResult;

double field(const std::string& text, const std::string& key) {
  std::smatch m;
  if (!std::regex_search(text, m, std::regex(key + ": ([0-9.eE+-]+)"))) return -1;
  return std::stod(m[1]);
}

struct Clip {
  const char* file;
  int source_frames;  // after dropping a rest-pose first frame
};

class ConvertClip : public ::testing::TestWithParam<Clip> {};

TEST_P(ConvertClip, ConvertsTo60FpsWithTheSourceDuration) {
  const Clip& c = GetParam();
  for (const char* ext : {".bvh", ".npz"}) {
    const std::string out = (std::filesystem::temp_directory_path() /
                             ("robustcap_cli_" + std::to_string(::getpid()) + "_" + c.file + ext)).string();
    const Result conv = run_cli("convert " + kCmu + c.file + " -o " + out + " --quiet");
    ASSERT_EQ(conv.exit_code, 0) << conv.output;
    const Result info = run_cli("info " + out);
    ASSERT_EQ(info.exit_code, 0) << info.output;
    std::filesystem::remove(out);
    EXPECT_DOUBLE_EQ(field(info.output, "fps"), 60.0) << info.output;
    const double source_duration = (c.source_frames - 1) / 120.0;
    EXPECT_NEAR(field(info.output, "duration_s"), source_duration, 1.0 / 60 + 1e-6) << info.output;
    EXPECT_NE(info.output.find("joints: 24"), std::string::npos) << info.output;
  }
}

INSTANTIATE_TEST_SUITE_P(Cmu, ConvertClip,
                         ::testing::Values(Clip{"01_01.bvh", 2751}, Clip{"02_01.bvh", 343}, Clip{"05_06.bvh", 885},
                                           Clip{"131_01.bvh", 994}, Clip{"131_02.bvh", 1247},
                                           Clip{"131_03.bvh", 1102}, Clip{"01_01.amc", 2751},
                                           Clip{"11_01.amc", 597}),
                         [](const auto& info) {
                           std::string n = info.param.file;
                           for (char& ch : n) ch = (ch == '.') ? '_' : ch;
                           return n;
                         });

TEST(ConvertCli, KeepRestFrameKeepsIt) {
  const std::string out = (std::filesystem::temp_directory_path() / ("robustcap_cli_keep_" + std::to_string(::getpid()) + ".bvh")).string();
  const Result conv = run_cli("convert " + kCmu + "01_01.bvh -o " + out + " --keep-rest-frame --fps 120");
  ASSERT_EQ(conv.exit_code, 0) << conv.output;
  const Result info = run_cli("info " + out);
  std::filesystem::remove(out);
  EXPECT_DOUBLE_EQ(field(info.output, "frames"), 2752) << info.output;
}

TEST(InfoCli, ListsEveryNpzArray) {
  const Result info = run_cli(std::string("info ") + ROBUSTCAP_TEST_DATA_DIR "/motion/amass_smplh_framerate.npz");
  ASSERT_EQ(info.exit_code, 0) << info.output;
  EXPECT_NE(info.output.find("poses: <f4 [7,156]"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("expected_joints: <f8 [7,24,3]"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("layout: amass"), std::string::npos) << info.output;
}

TEST(ConvertCli, BadInputExitsTwoWithOneLine) {
  const Result bad_unit = run_cli("convert " + kCmu + "02_01.bvh -o /tmp/x.bvh --unit furlongs");
  EXPECT_EQ(bad_unit.exit_code, 2);
  EXPECT_NE(bad_unit.output.find("furlongs"), std::string::npos) << bad_unit.output;
  const Result broken =
      run_cli(std::string("convert ") + ROBUSTCAP_TEST_DATA_DIR "/motion/broken/nan_value.bvh -o /tmp/x.bvh");
  EXPECT_EQ(broken.exit_code, 2);
  EXPECT_NE(broken.output.find("nan_value.bvh:34:"), std::string::npos) << broken.output;
  EXPECT_EQ(std::count(broken.output.begin(), broken.output.end(), '\n'), 1) << broken.output;
  const Result unknown = run_cli(std::string("convert ") + ROBUSTCAP_TEST_DATA_DIR "/motion/tiny.bvh -o /tmp/x.bvh");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.output.find("mappings tried"), std::string::npos) << unknown.output;
  const Result help = run_cli("convert --help");
  for (const char* option : {"--fps", "--unit", "--keep-rest-frame", "--body", "--asf", "--output"}) {
    EXPECT_NE(help.output.find(option), std::string::npos) << option;
  }
}

}  // namespace
