// Training behaviour: learning on real shards, seeded reproducibility, exact resume after an
// interruption, and every malformed-input case the trainer handles.
#include <gtest/gtest.h>

#include <map>

#include <fstream>
#include <sstream>

#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"
#include "robustcap/train/recipe.h"
#include "robustcap/train/trainer.h"
#include "robustcap/train/training_clip.h"
#include "train_support.h"

namespace robustcap::train {
namespace {

namespace fs = std::filesystem;

// Six 160-frame walks in 40-frame clips; walk_5 held out.
const TrainingSet& walk_data() {
  static const TrainingSet data = [] {
    testing::TempDir dir("shards");
    testing::write_walk_shards(dir.path(), 6, 160, 40);
    return split_by_sequence(load_shard_clips(dir.path()), {"walk_5"});
  }();
  return data;
}

TrainOptions tiny_options(const fs::path& work_dir) {
  TrainOptions o;
  o.work_dir = work_dir;
  o.batch_size = 4;  // several iterations per epoch, so shuffling and validation cadence matter
  o.threads = 1;
  o.seed = 42;
  return o;
}

NetRecipe tiny_recipe(Net net, int epochs) {
  NetRecipe r = make_recipe(net, Config::kSmall);
  r.hidden_size = 12;
  r.epochs = epochs;
  r.validate_every = 2;
  return r;
}

bool same_weights(const io::TensorMap& a, const io::TensorMap& b) {
  if (a.size() != b.size()) return false;
  for (const auto& [name, t] : a) {
    auto it = b.find(name);
    if (it == b.end() || it->second.shape != t.shape || it->second.values != t.values) return false;
  }
  return true;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(Shards, ClipsCarryTheShardArraysAndSplitBySequence) {
  const auto& data = walk_data();
  // 160 frames trimmed by one at each end (158) cut into 40-frame clips: 40, 40, 40, 38.
  EXPECT_EQ(data.train.size(), 5u * 4u);
  EXPECT_EQ(data.validation.size(), 4u);
  for (const auto& clip : data.validation) EXPECT_EQ(clip.sequence.find("walk_5"), 0u);
  EXPECT_EQ(data.train.back().frames, 38);
  for (const auto& clip : data.train) {
    ASSERT_EQ(clip.views.size(), 1u);
    // Root-frame orientation of the root IMU is the identity (the root frame is the root IMU's).
    for (int k = 0; k < 9; ++k) EXPECT_NEAR(clip.ori_root[5 * 9 + k], (k % 4 == 0) ? 1.0f : 0.0f, 1e-5f);
  }
}

TEST(Training, ReducesTheValidationErrorOfEveryLossKind) {
  for (Net net : {Net::kRnn2, Net::kRnn3, Net::kRnn7, Net::kRnn8}) {
    testing::TempDir dir("learn");
    NetRecipe recipe = tiny_recipe(net, 12);
    recipe.hidden_size = 24;
    recipe.learning_rate = 3e-3f;
    std::vector<EpochReport> reports;
    const auto result = train_network(recipe, walk_data(), tiny_options(dir.path()),
                                      [&](const EpochReport& r) { reports.push_back(r); });
    ASSERT_EQ(reports.size(), 12u);
    EXPECT_TRUE(result.finished);
    EXPECT_EQ(result.epochs_done, 12);
    // The contact BCE starts near its floor (pos_weight balances the classes), so it moves less.
    const double factor = net == Net::kRnn8 ? 0.97 : 0.8;
    EXPECT_LT(result.best_metric, factor * reports.front().validation_metric) << net_prefix(net);
    EXPECT_LT(reports.back().train_loss, reports.front().train_loss) << net_prefix(net);
    // log.csv: header plus one row per epoch; the SVG is a complete document.
    const auto csv = read_text(dir.path() / std::string(net_prefix(net)) / "log.csv");
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 13);
    const auto svg = read_text(dir.path() / std::string(net_prefix(net)) / "curve.svg");
    EXPECT_EQ(svg.rfind("<svg", 0), 0u);
    EXPECT_NE(svg.find("</svg>"), std::string::npos);
    EXPECT_NE(svg.find("<polyline"), std::string::npos);
  }
}

// bf16 mixed precision (the default where the CPU has AVX-512 BF16) learns as float32 does and
// still keeps and exports float32 weights.
TEST(Training, Bf16MixedPrecisionLearnsLikeFloat32) {
  if (!cpu_has_bf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  EXPECT_EQ(resolve_precision(Precision::kAuto), Precision::kBFloat16);
  NetRecipe recipe = tiny_recipe(Net::kRnn2, 10);
  recipe.hidden_size = 32;
  recipe.learning_rate = 3e-3f;
  std::map<Precision, NetTrainResult> results;
  std::map<Precision, io::TensorMap> weights;
  std::map<Precision, double> first;
  for (Precision p : {Precision::kFloat32, Precision::kBFloat16}) {
    testing::TempDir dir(std::string("precision_") + std::string(to_string(p)));
    auto options = tiny_options(dir.path());
    options.precision = p;
    results[p] = train_network(recipe, walk_data(), options,
                               [&](const EpochReport& r) { if (r.epoch == 1) first[p] = r.validation_metric; });
    weights[p] = best_weights(recipe, dir.path());
  }
  for (Precision p : {Precision::kFloat32, Precision::kBFloat16}) EXPECT_LT(results[p].best_metric, 0.8 * first[p]);
  EXPECT_LT(results[Precision::kBFloat16].best_metric, 1.25 * results[Precision::kFloat32].best_metric);
  EXPECT_FALSE(same_weights(weights[Precision::kFloat32], weights[Precision::kBFloat16]));
  EXPECT_EQ(parse_precision("bf16"), Precision::kBFloat16);
  EXPECT_THROW(parse_precision("fp16"), Error);
}

// rnn4 with loss_min_confidence: frames the detector lost (mean confidence at or below it) do not
// count, so labels there can be anything; without it they dominate the loss.
TEST(Training, LowConfidenceFramesDoNotCountForCameraNets) {
  TrainingSet data = walk_data();
  for (auto* side : {&data.train, &data.validation}) {
    for (auto& clip : *side) {
      for (auto& view : clip.views) {
        for (int t = 0; t < 10; ++t) {
          for (int n = 0; n < 33; ++n) view.kp2d_normalised[(t * 33 + n) * 3 + 2] = 0.1f;
          for (int k = 0; k < 69; ++k) view.joints_camera[t * 69 + k] = 1000.0f;
        }
      }
    }
  }
  NetRecipe recipe = tiny_recipe(Net::kRnn4, 2);
  double masked_loss = 0, plain_loss = 0;
  for (float threshold : {0.7f, 0.0f}) {
    testing::TempDir dir("confidence_" + std::to_string(static_cast<int>(threshold * 10)));
    recipe.loss_min_confidence = threshold;
    std::vector<EpochReport> reports;
    train_network(recipe, data, tiny_options(dir.path()), [&](const EpochReport& r) { reports.push_back(r); });
    (threshold > 0 ? masked_loss : plain_loss) = reports.back().train_loss;
    if (threshold > 0) EXPECT_LT(reports.back().validation_metric, 5.0);  // metres: the 1000s are not in it
  }
  EXPECT_LT(masked_loss, 1.0);
  EXPECT_GT(plain_loss, 1000.0);
  NetRecipe rnn2 = tiny_recipe(Net::kRnn2, 1);
  rnn2.loss_min_confidence = 0.7f;
  EXPECT_THROW(rnn2.validate(), Error);  // no keypoints to judge by
}

// The `cpu` recipe's cosine annealing: the base rate until anneal_from, then down to anneal_to.
TEST(Training, CosineAnnealingLowersTheRateToTheLastEpoch) {
  testing::TempDir dir("anneal");
  NetRecipe recipe = tiny_recipe(Net::kRnn3, 5);
  recipe.learning_rate = 1e-3f;
  recipe.anneal_from = 0.4f;  // epochs 1-2 at the base rate, 3-5 annealed
  recipe.anneal_to = 0.1f;
  std::vector<double> rates;
  train_network(recipe, walk_data(), tiny_options(dir.path()), [&](const EpochReport& r) { rates.push_back(r.learning_rate); });
  ASSERT_EQ(rates.size(), 5u);
  const double pi = 3.14159265358979323846;
  const auto cosine = [&](double t) { return 1e-3 * (0.1 + 0.9 * 0.5 * (1 + std::cos(pi * t))); };
  EXPECT_NEAR(rates[0], 1e-3, 1e-9 + 1e-6 * rates[0]);
  EXPECT_NEAR(rates[1], 1e-3, 1e-9 + 1e-6 * rates[1]);
  EXPECT_NEAR(rates[2], cosine(1.0 / 3), 1e-9 + 1e-6 * rates[2]);
  EXPECT_NEAR(rates[3], cosine(2.0 / 3), 1e-9 + 1e-6 * rates[3]);
  EXPECT_NEAR(rates[4], 1e-4, 1e-9 + 1e-6 * rates[4]);
  // The log carries the rate each epoch ran with.
  const auto csv = read_text(dir.path() / "rnn3" / "log.csv");
  EXPECT_NE(csv.find("\n5,"), std::string::npos);
}

TEST(Training, SameSeedSameWeightsOtherSeedOtherWeights) {
  testing::TempDir a("seed_a"), b("seed_b"), c("seed_c");
  const NetRecipe recipe = tiny_recipe(Net::kRnn8, 2);
  auto options = tiny_options(a.path());
  train_network(recipe, walk_data(), options);
  options.work_dir = b.path();
  train_network(recipe, walk_data(), options);
  options.work_dir = c.path();
  options.seed = 43;
  train_network(recipe, walk_data(), options);
  EXPECT_TRUE(same_weights(checkpoint_weights(recipe, a.path()), checkpoint_weights(recipe, b.path())));
  EXPECT_FALSE(same_weights(checkpoint_weights(recipe, a.path()), checkpoint_weights(recipe, c.path())));
}

// Interrupt after k epochs, resume, and end exactly where an uninterrupted run ends: rnn2 covers
// init_net and the validation-distance metric, rnn7 the plateau scheduler and the bone-FK loss,
// rnn6 the camera views and input noise.
class Resume : public ::testing::TestWithParam<Net> {};

TEST_P(Resume, InterruptedAndResumedRunEqualsUninterruptedRun) {
  const Net net = GetParam();
  NetRecipe recipe = tiny_recipe(net, 5);
  if (recipe.plateau_patience > 0) recipe.plateau_patience = 1;  // let the scheduler act in 5 epochs
  testing::TempDir straight("straight"), interrupted("interrupted");
  const auto full = train_network(recipe, walk_data(), tiny_options(straight.path()));
  ASSERT_TRUE(full.finished);

  auto options = tiny_options(interrupted.path());
  options.stop_after_epochs = 2;
  const auto part = train_network(recipe, walk_data(), options);
  EXPECT_FALSE(part.finished);
  EXPECT_EQ(part.epochs_done, 2);
  EXPECT_FALSE(same_weights(checkpoint_weights(recipe, straight.path()), checkpoint_weights(recipe, interrupted.path())));
  options.stop_after_epochs = 0;
  options.resume = true;
  const auto rest = train_network(recipe, walk_data(), options);
  EXPECT_TRUE(rest.finished);
  EXPECT_EQ(rest.epochs_done, 5);
  EXPECT_EQ(rest.best_epoch, full.best_epoch);
  EXPECT_EQ(rest.best_metric, full.best_metric);
  EXPECT_TRUE(same_weights(checkpoint_weights(recipe, straight.path()), checkpoint_weights(recipe, interrupted.path())));
  EXPECT_TRUE(same_weights(best_weights(recipe, straight.path()), best_weights(recipe, interrupted.path())));
  // The logs agree except for the wall-clock column.
  auto without_time = [](std::string csv) {
    std::string out;
    std::stringstream ss(csv);
    for (std::string line; std::getline(ss, line);) out += line.substr(0, line.rfind(',')) + "\n";
    return out;
  };
  const std::string name(net_prefix(net));
  EXPECT_EQ(without_time(read_text(straight.path() / name / "log.csv")),
            without_time(read_text(interrupted.path() / name / "log.csv")));
}

INSTANTIATE_TEST_SUITE_P(Nets, Resume, ::testing::Values(Net::kRnn2, Net::kRnn7, Net::kRnn6),
                         [](const auto& info) { return std::string(net_prefix(info.param)); });

TEST(Resume, WithoutCheckpointStartsFresh) {
  testing::TempDir a("fresh_a"), b("fresh_b");
  const NetRecipe recipe = tiny_recipe(Net::kRnn3, 1);
  auto options = tiny_options(a.path());
  options.resume = true;  // nothing to resume: same as a fresh run
  train_network(recipe, walk_data(), options);
  options.resume = false;
  options.work_dir = b.path();
  train_network(recipe, walk_data(), options);
  EXPECT_TRUE(same_weights(checkpoint_weights(recipe, a.path()), checkpoint_weights(recipe, b.path())));
}

TEST(Resume, RejectsACheckpointOfAnotherWidthOrACorruptOne) {
  testing::TempDir dir("bad_ckpt");
  NetRecipe recipe = tiny_recipe(Net::kRnn3, 1);
  auto options = tiny_options(dir.path());
  train_network(recipe, walk_data(), options);
  NetRecipe wider = recipe;
  wider.hidden_size = 16;
  options.resume = true;
  wider.epochs = 2;
  EXPECT_THROW(train_network(wider, walk_data(), options), Error);
  EXPECT_THROW(best_weights(wider, dir.path()), Error);
  { std::ofstream(dir.path() / "rnn3" / "checkpoint.pt", std::ios::trunc) << "not a checkpoint"; }
  recipe.epochs = 2;
  try {
    train_network(recipe, walk_data(), options);
    FAIL() << "corrupt checkpoint accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kFormat);
    EXPECT_NE(std::string(e.what()).find("checkpoint.pt"), std::string::npos);
  }
}

TEST(Malformed, ClipSizesAreChecked) {
  TrainingClip clip = walk_data().train.front();
  clip.validate();
  clip.contact.pop_back();
  try {
    clip.validate();
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(std::string(e.what()).find("contact"), std::string::npos);
  }
  TrainingClip view_clip = walk_data().train.front();
  view_clip.views[0].kp2d_raw.resize(5);
  EXPECT_THROW(view_clip.validate(), Error);
  TrainingClip empty = walk_data().train.front();
  empty.frames = 0;
  EXPECT_THROW(empty.validate(), Error);
}

TEST(Malformed, SplitNeedsBothSidesAndKnownNames) {
  auto clips = walk_data().train;
  EXPECT_THROW(split_by_sequence(clips, {"no_such_walk"}), Error);
  EXPECT_THROW(split_by_sequence(clips, {}), Error);  // nothing held out
  EXPECT_THROW(split_by_sequence(clips, {"walk_0", "walk_1", "walk_2", "walk_3", "walk_4"}), Error);  // no training
}

TEST(Recipe, CpuConfigIsTheDefaultModelRecipe) {
  EXPECT_EQ(parse_config("cpu"), Config::kCpu);
  EXPECT_EQ(to_string(Config::kCpu), "cpu");
  const std::map<Net, int> widths = {{Net::kRnn2, 256}, {Net::kRnn3, 128}, {Net::kRnn4, 384},
                                     {Net::kRnn6, 192}, {Net::kRnn7, 256}, {Net::kRnn8, 128}};
  for (const auto& [net, width] : widths) {
    const NetRecipe r = make_recipe(net, Config::kCpu);
    EXPECT_EQ(r.hidden_size, width) << net_prefix(net);
    EXPECT_FLOAT_EQ(r.learning_rate, 1e-3f) << net_prefix(net);
    EXPECT_GT(r.anneal_from, 0.0f);
    // Everything else is the paper's recipe (spec §7.2).
    const NetRecipe paper = make_recipe(net, Config::kPaper);
    EXPECT_EQ(r.loss, paper.loss);
    EXPECT_EQ(r.dropout, net == Net::kRnn4 ? 0.1f : paper.dropout);
    EXPECT_EQ(r.loss_min_confidence, r.source == Source::kCameraViews ? 0.7f : 0.0f);
    EXPECT_EQ(r.noise.size(), paper.noise.size());
  }
}

TEST(Malformed, OptionsRecipesAndNames) {
  TrainOptions o = tiny_options("work");
  o.validate();
  auto bad = o;
  bad.batch_size = 0;
  EXPECT_THROW(bad.validate(), Error);
  bad = o;
  bad.threads = 0;
  EXPECT_THROW(bad.validate(), Error);
  bad = o;
  bad.epochs = 0;
  EXPECT_THROW(bad.validate(), Error);
  bad = o;
  bad.device = "tpu";
  EXPECT_THROW(bad.validate(), Error);
  bad = o;
  bad.work_dir.clear();
  EXPECT_THROW(bad.validate(), Error);
  NetRecipe r = make_recipe(Net::kRnn7, Config::kPaper);
  r.validate();
  EXPECT_FLOAT_EQ(r.dropout, 0.1f);
  EXPECT_EQ(make_recipe(Net::kRnn4, Config::kPaper).hidden_size, 1280);
  EXPECT_FLOAT_EQ(make_recipe(Net::kRnn4, Config::kPaper).learning_rate, 1e-4f);
  r.hidden_size = 0;
  EXPECT_THROW(r.validate(), Error);
  r = make_recipe(Net::kRnn3, Config::kSmall);
  r.noise[0].end = 500;
  EXPECT_THROW(r.validate(), Error);
  EXPECT_THROW(parse_config("medium"), Error);
  EXPECT_THROW(parse_net("rnn5"), Error);
  EXPECT_EQ(parse_net("rnn6"), Net::kRnn6);
}

TEST(Malformed, ContactLabelsWithoutAnyContact) {
  TrainingSet data = walk_data();
  for (auto& clip : data.train) std::fill(clip.contact.begin(), clip.contact.end(), 0.0f);
  testing::TempDir dir("no_contact");
  EXPECT_THROW(train_network(tiny_recipe(Net::kRnn8, 1), data, tiny_options(dir.path())), Error);
}

TEST(Malformed, ShardFolders) {
  testing::TempDir empty("empty_shards");
  EXPECT_THROW(load_shard_clips(empty.path()), Error);
  EXPECT_THROW(load_shard_clips(empty.path() / "missing"), Error);
  // A shard without one of its arrays names the file and the array.
  testing::TempDir dir("cut_shards");
  testing::write_walk_shards(dir.path(), 1, 100, 40);
  const auto shard = dir.path() / "shard_00000.npz";
  auto npz = io::read_npz(shard);
  io::NpzFile cut("shard");
  for (const auto& [key, array] : npz.entries())
    if (key != "contact") cut.set(key, array);
  io::write_npz(shard, cut);
  try {
    load_shard_clips(dir.path());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("contact"), std::string::npos);
  }
  // A shard written with another velocity scale is refused.
  npz.set("velocity_scale", io::NpyArray::scalar_f64(2.0));
  io::write_npz(shard, npz);
  EXPECT_THROW(load_shard_clips(dir.path()), Error);
}

}  // namespace
}  // namespace robustcap::train
