// `robustcap train` end to end: shards in, a .safetensors the runtime loads, logs and plots out.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "train_support.h"

namespace robustcap::train {
namespace {

namespace fs = std::filesystem;

int run_cli(const std::string& args, const fs::path& log) {
  const std::string command = std::string(ROBUSTCAP_CLI) + " " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(CliTrain, TrainsAllSixNetsIntoALoadableModel) {
  testing::TempDir dir("cli");
  testing::write_walk_shards(dir.path() / "shards", 3, 120, 60);
  const auto model = dir.path() / "model.safetensors";
  const std::string common = "train --data " + (dir.path() / "shards").string() +
                             " --config small --holdout walk_2 --threads 1 --batch 4 --seed 3"
                             " --width rnn2=8 --width rnn3=8 --width rnn4=8 --width rnn6=8 --width rnn7=8 --width rnn8=8"
                             " -o " + model.string();
  ASSERT_EQ(run_cli(common + " --epochs 2", dir.path() / "log.txt"), 0) << read_text(dir.path() / "log.txt");
  const auto log = read_text(dir.path() / "log.txt");
  EXPECT_NE(log.find("epoch 2/2"), std::string::npos) << log;
  EXPECT_NE(log.find("ETA"), std::string::npos);
  const auto weights = fusion::MethodWeights::load(model);
  EXPECT_EQ(weights.width(fusion::Net::kRnn4), 8);
  // The export records the frame rate and velocity scale it was trained for; the loader checks them.
  const auto metadata = io::read_safetensors(model).metadata;
  EXPECT_EQ(metadata.at("robustcap.fps"), "60");
  EXPECT_EQ(metadata.at("robustcap.velocity_scale"), "3");
  for (const char* net : {"rnn2", "rnn3", "rnn4", "rnn6", "rnn7", "rnn8"}) {
    const auto csv = read_text(fs::path(model.string() + ".work") / net / "log.csv");
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 3) << net;
    EXPECT_TRUE(fs::exists(fs::path(model.string() + ".work") / net / "curve.svg")) << net;
  }
  // Stopping early reports exit code 3; --resume then finishes the remaining epoch.
  ASSERT_EQ(run_cli(common + " --nets rnn3 --epochs 3 --resume --stop-after 0", dir.path() / "log2.txt"), 0)
      << read_text(dir.path() / "log2.txt");
  const auto csv = read_text(fs::path(model.string() + ".work") / "rnn3" / "log.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 4);
}

TEST(CliTrain, StopAfterExitsWithThree) {
  testing::TempDir dir("cli_stop");
  testing::write_walk_shards(dir.path() / "shards", 2, 100, 50);
  const std::string args = "train --data " + (dir.path() / "shards").string() +
                           " --nets rnn8 --width rnn8=8 --holdout walk_1 --epochs 3 --stop-after 1 --threads 1 -o " +
                           (dir.path() / "m.safetensors").string();
  EXPECT_EQ(run_cli(args, dir.path() / "log.txt"), 3) << read_text(dir.path() / "log.txt");
}

TEST(CliTrain, BadArgumentsAreOneLineErrors) {
  testing::TempDir dir("cli_bad");
  testing::write_walk_shards(dir.path() / "shards", 2, 100, 50);
  const std::string data = " --data " + (dir.path() / "shards").string() + " -o " + (dir.path() / "m.safetensors").string();
  const auto log = dir.path() / "log.txt";
  EXPECT_EQ(run_cli("train" + data + " --width rnn4", log), 2);
  EXPECT_NE(read_text(log).find("expected NET=WIDTH"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_cli("train" + data + " --width rnn4=abc", log), 2);
  EXPECT_EQ(run_cli("train" + data + " --width rnn4=1.5", log), 2);
  EXPECT_EQ(run_cli("train" + data + " --lr rnn4=-1e-3", log), 2);
  EXPECT_NE(read_text(log).find("--lr rnn4=-1e-3: expected a positive number"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_cli("train" + data + " --lr rnn4", log), 2);
  EXPECT_NE(read_text(log).find("expected NET=RATE"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_cli("train" + data + " --nets rnn5", log), 2);
  EXPECT_NE(read_text(log).find("rnn5"), std::string::npos);
  EXPECT_EQ(run_cli("train" + data + " --config huge", log), 2);
  EXPECT_EQ(run_cli("train" + data + " --holdout nope", log), 2);
  EXPECT_EQ(run_cli("train" + data + " --threads 0", log), 2);
  EXPECT_EQ(run_cli("train --data " + (dir.path() / "none").string() + " -o x.safetensors", log), 2);
  EXPECT_EQ(run_cli("train --help", log), 0);
  for (const char* option : {"--data", "--config", "--nets", "--width", "--epochs", "--threads", "--seed", "--resume",
                             "--stop-after", "--device", "--work-dir", "--holdout", "--batch", "--lr", "-o"})
    EXPECT_NE(read_text(log).find(option), std::string::npos) << option;
}

}  // namespace
}  // namespace robustcap::train
