// End-to-end: `robustcap demo` on the first seconds of the bundled held-out clip (--frames keeps it
// quick) with the reference weights. It writes every file it names; result.npz keeps the result-file
// contract and equals what `robustcap run` makes of the demo's own sensors.npz; its metrics equal
// `robustcap eval` on the same files; all three confidence regimes occur; result.bvh reads back
// with robustcap's BVH reader (and assimp when installed) as the result moved rigidly into the
// output frame, on the floor at the origin (with --origin camera: the result turned Y-up); the report
// renders in headless Chromium; bad options give one line and exit code 2.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/io/bvh.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/floor_placement.h"
#include "robustcap/motion/motion_file.h"

#include "cli_runner.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kWeights = kData / "reference" / "w64" / "weights.pt";
constexpr int kFrames = 240;  // 4 s at 60 fps: occlusions from frame 84, lost 132-151

using testing::have_browser;
using testing::kNeedsBrowser;
using testing::run_cli_split;
using testing::run_command_split;
using testing::slurp;
using testing::web_check;
using Result = testing::SplitResult;

class DemoCli : public ::testing::Test {
 protected:
  // One demo run shared by the suite: it is the expensive part.
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("robustcap_cli_demo_" + std::to_string(::getpid()));
    fs::create_directories(root_);
    first_ = new Result(run_cli_split(demo_args(root_ / "out"), root_));
  }
  static void TearDownTestSuite() {
    delete first_;
    first_ = nullptr;
    fs::remove_all(root_);
  }
  void SetUp() override {
    dir_ = root_ / ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::create_directories(dir_);
  }

  static std::string demo_args(const fs::path& out, const std::string& extra = "") {
    return "demo -o " + out.string() + " --weights " + kWeights.string() + " --frames " + std::to_string(kFrames) +
           (extra.empty() ? "" : " " + extra);
  }
  Result cli(const std::string& args) { return run_cli_split(args, dir_); }
  Result shell(const std::string& command) { return run_command_split(command, dir_); }
  void expect_error(const std::string& args, const std::string& needle) {
    const Result r = cli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.out << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << args << "\nstderr: " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  static fs::path out() { return root_ / "out"; }
  static const Result& first() { return *first_; }

  static fs::path root_;
  static Result* first_;
  fs::path dir_;
};

fs::path DemoCli::root_;
Result* DemoCli::first_ = nullptr;

TEST_F(DemoCli, RunsAndWritesEveryFileItNames) {
  ASSERT_EQ(first().exit_code, 0) << first().out << first().err;
  for (const char* f : {"result.npz", "result_imu_only.npz", "result.bvh", "sensors.npz", "metrics.json", "report.html"}) {
    EXPECT_TRUE(fs::is_regular_file(out() / f)) << f;
    EXPECT_NE(first().out.find(f), std::string::npos) << "the demo names " << f;
    EXPECT_GT(fs::file_size(out() / f), 100u) << f;
  }
  for (const char* f : {"fusion_error_over_time.svg", "imu_only_error_over_time.svg", "fusion_confidence_contact.svg",
                        "summary_per_sequence.svg"}) {
    const std::string svg = slurp(out() / "plots" / f);
    EXPECT_EQ(svg.rfind("<svg", 0), 0u) << f;
  }
  // The table has both runs and the regime counts, and the output folder and elapsed time are said.
  for (const char* s : {"MPJPE", "PA-MPJPE", "SIP", "Jitter", "TranErr", "fusion", "imu_only", "confidence regimes",
                        "wrote to", "finished in"})
    EXPECT_NE(first().out.find(s), std::string::npos) << s << "\n" << first().out;
}

TEST_F(DemoCli, ResultFollowsTheResultFileContract) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const io::NpzFile r = io::read_npz(out() / "result.npz");
  for (const char* key : {"pose", "tran", "confidence", "contact"}) {
    ASSERT_TRUE(r.contains(key)) << key;
    EXPECT_EQ(r.at(key).dtype, io::DType::kF4) << key;
  }
  const auto pose = r.at_shape("pose", {kFrames, 24, 3, 3}).to_f32();
  const auto tran = r.at_shape("tran", {kFrames, 3}).to_f32();
  const auto conf = r.at_shape("confidence", {kFrames}).to_f32();
  const auto contact = r.at_shape("contact", {kFrames, 2}).to_f32();
  for (std::size_t i = 0; i < pose.size() / 9; ++i) {
    Eigen::Matrix3f R;
    for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = pose[i * 9 + k];
    ASSERT_LT((R.transpose() * R - Eigen::Matrix3f::Identity()).cwiseAbs().maxCoeff(), 1e-4f) << "rotation " << i;
    ASSERT_NEAR(R.determinant(), 1.0f, 1e-4f) << "rotation " << i;
  }
  for (float v : tran) ASSERT_TRUE(std::isfinite(v));
  for (float v : conf) ASSERT_TRUE(v >= 0.0f && v <= 1.0f) << v;
  for (float v : contact) ASSERT_TRUE(v >= 0.0f && v <= 1.0f) << v;
}

TEST_F(DemoCli, ResultEqualsRunOnTheDemoSensors) {
  // The demo and `robustcap run` share the sensor-file path: run on the written sensors.npz must
  // reproduce result.npz bit for bit, and --no-vision result_imu_only.npz.
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const std::string sensors = (out() / "sensors.npz").string();
  ASSERT_EQ(cli("run " + sensors + " --weights " + kWeights.string() + " -q -o " + (dir_ / "run.npz").string())
                .exit_code,
            0);
  ASSERT_EQ(cli("run " + sensors + " --weights " + kWeights.string() + " -q --no-vision -o " + (dir_ / "imu.npz").string())
                .exit_code,
            0);
  const io::NpzFile demo = io::read_npz(out() / "result.npz"), run = io::read_npz(dir_ / "run.npz");
  const io::NpzFile demo_imu = io::read_npz(out() / "result_imu_only.npz"), run_imu = io::read_npz(dir_ / "imu.npz");
  for (const char* key : {"pose", "tran", "confidence", "contact"}) {
    EXPECT_EQ(demo.at(key).to_f32(), run.at(key).to_f32()) << key;
    EXPECT_EQ(demo_imu.at(key).to_f32(), run_imu.at(key).to_f32()) << key;
  }
  // Vision off changes the root (no visual root, spec 5.4 step 13) and every confidence is 0.
  EXPECT_NE(demo.at("tran").to_f32(), demo_imu.at("tran").to_f32());
  for (float c : demo_imu.at("confidence").to_f32()) EXPECT_EQ(c, 0.0f);
}

TEST_F(DemoCli, MetricsEqualEvalOnTheWrittenFiles) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const fs::path json = dir_ / "eval.json";
  ASSERT_EQ(cli("eval " + (out() / "result.npz").string() + " --truth " + (out() / "sensors.npz").string() + " --json " +
                json.string())
                .exit_code,
            0);
  const nlohmann::json demo = nlohmann::json::parse(slurp(out() / "metrics.json"))["sequences"][0];
  const nlohmann::json eval = nlohmann::json::parse(slurp(json))["sequences"][0];
  EXPECT_EQ(demo["frames"].get<int>(), kFrames);
  for (const char* key : {"mpjpe_m", "pa_mpjpe_m", "sip_error_deg", "angular_error_deg", "joint_position_error_cm",
                          "jitter_km_s3", "truth_jitter_km_s3"})
    EXPECT_DOUBLE_EQ(demo[key].get<double>(), eval[key].get<double>()) << key;
  for (const char* a : {"none", "first", "last"})
    EXPECT_DOUBLE_EQ(demo["translation_error_m"][a].get<double>(), eval["translation_error_m"][a].get<double>()) << a;
  EXPECT_EQ(demo["episodes"].size(), 4u);
}

TEST_F(DemoCli, AllThreeConfidenceRegimesOccur) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const nlohmann::json j = nlohmann::json::parse(slurp(out() / "metrics.json"));
  const nlohmann::json& fused = j["sequences"][0]["regime_frames"];
  const nlohmann::json& imu = j["sequences"][1]["regime_frames"];
  EXPECT_GT(fused["high"].get<int>(), 0);
  EXPECT_GT(fused["lerp"].get<int>(), 0);
  EXPECT_GT(fused["low"].get<int>(), 0);
  EXPECT_EQ(fused["high"].get<int>() + fused["lerp"].get<int>() + fused["low"].get<int>(), kFrames);
  EXPECT_EQ(imu["low"].get<int>(), kFrames);
  // The counts follow the confidences written to result.npz (conf_lo 0.7, conf_hi 0.8).
  int high = 0, lerp = 0;
  for (float c : io::read_npz(out() / "result.npz").at("confidence").to_f32()) {
    high += c >= 0.8f;
    lerp += c > 0.7f && c < 0.8f;
  }
  EXPECT_EQ(fused["high"].get<int>(), high);
  EXPECT_EQ(fused["lerp"].get<int>(), lerp);
}

// The result's camera-frame pose and root, frame t, as Eigen types.
Eigen::Matrix3f result_rotation(const std::vector<float>& pose, int t, int j) {
  Eigen::Matrix3f R;
  for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = pose[(t * 24 + j) * 9 + k];
  return R;
}

TEST_F(DemoCli, CameraOriginBvhReadsBackAsTheFusedMotionTurnedYUp) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const Result camera = cli(demo_args(dir_ / "camera", "-q --origin camera"));
  ASSERT_EQ(camera.exit_code, 0) << camera.err;
  const io::BvhFile bvh = io::read_bvh(dir_ / "camera" / "result.bvh");
  EXPECT_EQ(bvh.frames, kFrames);
  EXPECT_NEAR(bvh.fps(), 60.0, 1e-6);
  EXPECT_GE(bvh.joints.size(), 24u);
  const body::BodyModel body = body::BodyModel::default_body();
  const motion::Motion m = motion::load_motion(dir_ / "camera" / "result.bvh", body);
  ASSERT_EQ(m.frames(), kFrames);
  const io::NpzFile r = io::read_npz(dir_ / "camera" / "result.npz");
  const auto pose = r.at("pose").to_f32(), tran = r.at("tran").to_f32();
  double worst_rot = 0, worst_pos = 0;
  for (int t = 0; t < kFrames; ++t) {
    // world = camera turned 180 degrees about x: (x, y, z) -> (x, -y, -z).
    const Eigen::Vector3f want(tran[t * 3], -tran[t * 3 + 1], -tran[t * 3 + 2]);
    worst_pos = std::max(worst_pos, double((m.root_positions[t] - want).norm()));
    for (int j = 0; j < 24; ++j) {
      Eigen::Matrix3f R = result_rotation(pose, t, j);
      if (j == 0) R = Eigen::Vector3f(1, -1, -1).asDiagonal() * R;
      worst_rot = std::max(worst_rot, double((m.frame_rotations(t)[j] - R).cwiseAbs().maxCoeff()));
    }
  }
  EXPECT_LT(worst_pos, 1e-4);
  EXPECT_LT(worst_rot, 1e-4);
}

TEST_F(DemoCli, BvhStandsOnTheFloorAtTheOriginInTheGravityAlignedFrame) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const body::BodyModel body = body::BodyModel::default_body();
  const motion::Motion m = motion::load_motion(out() / "result.bvh", body);
  ASSERT_EQ(m.frames(), kFrames);
  const io::NpzFile r = io::read_npz(out() / "result.npz");
  const auto pose = r.at("pose").to_f32(), tran = r.at("tran").to_f32();
  const auto g = io::read_npz(out() / "sensors.npz").at("gravity").to_f32();
  const Eigen::Matrix3f world_R_camera = eval::world_R_camera_gravity_aligned(Eigen::Vector3f(g[0], g[1], g[2]));
  // One translation for the whole take: the motion is the result moved rigidly.
  const Eigen::Vector3f offset = m.root_positions[0] - world_R_camera * Eigen::Vector3f(tran[0], tran[1], tran[2]);
  double worst_rot = 0, worst_pos = 0;
  for (int t = 0; t < kFrames; ++t) {
    const Eigen::Vector3f want = world_R_camera * Eigen::Vector3f(tran[t * 3], tran[t * 3 + 1], tran[t * 3 + 2]) + offset;
    worst_pos = std::max(worst_pos, double((m.root_positions[t] - want).norm()));
    const Eigen::Matrix3f R0 = world_R_camera * result_rotation(pose, t, 0);
    worst_rot = std::max(worst_rot, double((m.frame_rotations(t)[0] - R0).cwiseAbs().maxCoeff()));
  }
  EXPECT_LT(worst_pos, 1e-4);
  EXPECT_LT(worst_rot, 1e-4);
  // BVH keeps 6 decimals of centimetre-scale numbers: the floor and origin to well under a millimetre.
  EXPECT_NEAR(motion::lowest_sole_height(m, body), 0.0f, 1e-4f);
  EXPECT_LT(std::hypot(m.root_positions[0].x(), m.root_positions[0].z()), 1e-4f);
}

TEST_F(DemoCli, ConvertOfTheResultFileWritesTheDemosBvh) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  const Result r = cli("convert " + (out() / "result.npz").string() + " -o " + (dir_ / "c.bvh").string() +
                       " --sensors " + (out() / "sensors.npz").string() + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const body::BodyModel body = body::BodyModel::default_body();
  const motion::Motion demo = motion::load_motion(out() / "result.bvh", body);
  const motion::Motion converted = motion::load_motion(dir_ / "c.bvh", body);
  ASSERT_EQ(converted.frames(), demo.frames());
  double worst_pos = 0, worst_rot = 0;
  for (int t = 0; t < demo.frames(); ++t) {
    worst_pos = std::max(worst_pos, double((converted.root_positions[t] - demo.root_positions[t]).norm()));
    for (int j = 0; j < 24; ++j)
      worst_rot = std::max(worst_rot,
                           double((converted.frame_rotations(t)[j] - demo.frame_rotations(t)[j]).cwiseAbs().maxCoeff()));
  }
  EXPECT_LT(worst_pos, 1e-5);
  EXPECT_LT(worst_rot, 1e-5);
}

TEST_F(DemoCli, ConvertRefusesABrokenResultAndSensorsForAMotionFile) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  io::NpzFile broken = io::read_npz(out() / "result.npz");
  std::vector<float> pose = broken.at("pose").to_f32();
  pose[(3 * 24 + 5) * 9] = 2.0f;  // frame 3, joint 5: no longer a rotation
  broken.set("pose", io::NpyArray::from_f32({kFrames, 24, 3, 3}, pose));
  io::write_npz(dir_ / "broken.npz", broken);
  expect_error("convert " + (dir_ / "broken.npz").string() + " -o " + (dir_ / "b.bvh").string(),
               "broken.npz: pose frame 3 joint 5: expected a rotation matrix");
  EXPECT_FALSE(fs::exists(dir_ / "b.bvh"));
  expect_error("convert " + (fs::path(ROBUSTCAP_SOURCE_DIR) / "data" / "cmu" / "02_01.bvh").string() + " -o " +
                   (dir_ / "m.bvh").string() + " --sensors " + (out() / "sensors.npz").string(),
               "--sensors: only a result file");
}

TEST_F(DemoCli, BvhOpensInAssimp) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  if (shell("command -v assimp").exit_code != 0) GTEST_SKIP() << "assimp (Debian assimp-utils) is not installed";
  const Result r = shell("assimp info " + (out() / "result.bvh").string());
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  // assimp counts the 24 joints (+ end sites) as nodes and the motion as one animation.
  EXPECT_NE(r.out.find("Animations"), std::string::npos) << r.out;
}

TEST_F(DemoCli, ReportRendersInHeadlessChromium) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  if (!have_browser()) GTEST_SKIP() << kNeedsBrowser;
  const fs::path png = dir_ / "report.png";
  const std::string html = (out() / "report.html").string();
  const Result r = shell("node " + web_check("report_check.mjs").string() + " " + html + " " + png.string());
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("report ok"), std::string::npos) << r.out << r.err;
}

// --refine: the refined run beside the online one, in the table, the files, and the report (its
// skeleton, summary row and error curve), which still renders without a console error.
TEST_F(DemoCli, RefineAddsTheRefinedRunToTheTableFilesAndReport) {
  const fs::path o = dir_ / "refined";
  const Result r = cli(demo_args(o, "--refine"));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  for (const char* s : {"fusion_refined", "result_refined.npz", "reprojection", "pose_prior", "smooth_3d"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
  EXPECT_EQ(io::read_npz(o / "result_refined.npz").at("pose").shape, (std::vector<std::int64_t>{kFrames, 24, 3, 3}));
  EXPECT_TRUE(fs::is_regular_file(o / "result_refined.bvh"));
  // The fused run itself is the one without --refine.
  EXPECT_EQ(io::read_npz(o / "result.npz").at("pose").to_f32(), io::read_npz(out() / "result.npz").at("pose").to_f32());
  const std::string html = slurp(o / "report.html");
  EXPECT_NE(html.find("fusion refined"), std::string::npos);
  EXPECT_NE(html.find("\"refined\":["), std::string::npos) << "the refined joints in the 3D view";
  EXPECT_NE(html.find("MPJPE refined"), std::string::npos) << "the refined error curve";
  const std::string metrics = slurp(o / "metrics.json");
  EXPECT_NE(metrics.find("fusion_refined"), std::string::npos);
  if (!have_browser()) GTEST_SKIP() << kNeedsBrowser;
  const Result page = shell("node " + web_check("report_check.mjs").string() + " " + (o / "report.html").string() + " " +
                            (dir_ / "refined.png").string());
  EXPECT_EQ(page.exit_code, 0) << page.out << page.err;
}

TEST_F(DemoCli, SameSeedSameFilesOtherSeedOtherSensors) {
  ASSERT_EQ(first().exit_code, 0) << first().err;
  ASSERT_EQ(cli(demo_args(dir_ / "again", "-q")).exit_code, 0);
  ASSERT_EQ(cli(demo_args(dir_ / "seed8", "-q --seed 8")).exit_code, 0);
  EXPECT_EQ(slurp(dir_ / "again" / "sensors.npz"), slurp(out() / "sensors.npz"));
  EXPECT_EQ(slurp(dir_ / "again" / "result.npz"), slurp(out() / "result.npz"));
  EXPECT_NE(slurp(dir_ / "seed8" / "sensors.npz"), slurp(out() / "sensors.npz"));
}

TEST_F(DemoCli, DataDirResolvesRelativePaths) {
  // --weights relative to --data-dir; the clip given absolute is used as is.
  const std::string clip = (fs::path(ROBUSTCAP_SOURCE_DIR) / "data" / "cmu" / "131_03.bvh").string();
  const Result r = cli("demo -q -o " + (dir_ / "o").string() + " --data-dir " + kData.string() +
                       " --weights reference/w64/weights.pt --frames 60 --clip " + clip);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(dir_ / "o" / "result.npz"));
  expect_error("demo -q -o " + (dir_ / "p").string() + " --data-dir " + kData.string() + " --frames 60 --clip " + clip,
               "default.safetensors: no such file");
  expect_error("demo -q -o " + (dir_ / "p").string() + " --data-dir " + kData.string() + " --frames 60",
               "data/cmu/131_03.bvh: no such file");
}

TEST_F(DemoCli, BadOptionsAreNamed) {
  const std::string base = "demo -q -o " + (dir_ / "o").string() + " --weights " + kWeights.string();
  expect_error(base + " --frames 100000", "--frames: expected at most");
  expect_error(base + " --frames 30", "expected at least 60 frames");
  expect_error(base + " --clip " + (dir_ / "missing.bvh").string(), "missing.bvh: no such file");
  expect_error("demo -q -o " + (dir_ / "o").string() + " --weights " + (dir_ / "none.safetensors").string(),
               "none.safetensors: no such file");
}

TEST_F(DemoCli, HelpExplainsEveryOption) {
  const Result r = cli("demo --help");
  ASSERT_EQ(r.exit_code, 0);
  for (const char* o : {"--output", "--clip", "--weights", "--data-dir", "--seed", "--frames", "--quiet"})
    EXPECT_NE(r.out.find(o), std::string::npos) << o;
  const Result top = cli("--help");
  EXPECT_NE(top.out.find("demo"), std::string::npos);
}

}  // namespace
}  // namespace robustcap
