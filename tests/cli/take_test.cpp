// Takes end to end: `robustcap simulate` into `serve --record-dir`, a take started and stopped over
// HTTP (what the viewer's take panel does), then `take export`: its sensor file through `run` gives
// the live poses bit for bit (so does `replay -o`), its BVH opens in assimp with the take's frame
// count, its AMASS file reads back in `robustcap info` at the take's duration, and a cut keeps the
// frames asked for.
// `take list` on a folder of three takes and two foreign files lists the takes and names the others
// unreadable. A server killed with SIGKILL about 3 s into a take still exports every frame up to the
// last 100 ms.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "robustcap/io/npy.h"

#include "cli_runner.h"
#include "loopback.h"
#include "serve_process.h"

namespace fs = std::filesystem;

namespace robustcap {
namespace {

using testing::CliResult;
using testing::http_request;
using testing::port_after;
using testing::run_cli;
using testing::run_command;
using testing::ServeProcess;
using testing::TestDir;

const fs::path kData = ROBUSTCAP_TEST_DATA_DIR;
const fs::path kWeights = kData / "reference" / "w64" / "weights.pt";
const fs::path kClip = kData / "live" / "cmu_02_01_2s.bvh";
constexpr int kClipFrames = 120;

class TakeCli : public ::testing::Test {
 protected:
  // serve --record-dir DIR/takes on free ports; returns false when it did not start.
  bool start_server() {
    const std::string line = server_.start(dir_, {"--weights", kWeights.string(), "--udp-port", "0", "--http-port", "0",
                                                  "--unity-port", "-1", "--record-dir", (dir_ / "takes").string(), "-q"});
    udp_ = port_after(line, "udp 127.0.0.1:");
    http_ = port_after(line, "http://127.0.0.1:");
    return udp_ > 0 && http_ > 0;
  }
  nlohmann::json take(const std::string& body) {
    const testing::HttpResponse r = http_request(http_, "POST", "/take", body);
    EXPECT_EQ(r.status, 200) << body << ": " << r.body;
    return nlohmann::json::parse(r.body, nullptr, false);
  }
  std::uint64_t poses() {
    const auto j = nlohmann::json::parse(http_request(http_, "GET", "/stats").body, nullptr, false);
    return j.is_object() ? j["poses"].get<std::uint64_t>() : 0;
  }
  // Waits (10 s at most) until the server has made `n` poses in all.
  bool wait_for_poses(std::uint64_t n) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (poses() < n && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return poses() >= n;
  }
  // One take of the clip (its first `frames` frames, fast), named `name`; returns its file.
  std::string record(const std::string& name, int frames, std::uint64_t& total) {
    const auto started = take(nlohmann::json{{"action", "start"}, {"name", name}}.dump());
    const CliResult sim = run_cli("simulate " + kClip.string() + " --to 127.0.0.1:" + std::to_string(udp_) +
                                  " --fast -q --seed 4 --max-frames " + std::to_string(frames));
    EXPECT_EQ(sim.exit_code, 0) << sim.output;
    total += static_cast<std::uint64_t>(frames);
    EXPECT_TRUE(wait_for_poses(total));
    const auto stopped = take(R"({"action":"stop"})");
    EXPECT_EQ(stopped["last"]["poses"], frames) << stopped.dump();
    return started["file"].get<std::string>();
  }

  TestDir dir_{"robustcap_take"};
  ServeProcess server_;  // declared after dir_: killed before dir_ is removed
  int udp_ = -1, http_ = -1;
};

std::vector<float> f32(const fs::path& file, const std::string& key) { return io::read_npz(file).at(key).to_f32(); }

TEST_F(TakeCli, ASimulatedTakeExportsToFilesRunAssimpAndInfoRead) {
  ASSERT_TRUE(start_server()) << server_.errors();
  std::uint64_t total = 0;
  const std::string file = record("walk 1", kClipFrames, total);
  EXPECT_EQ(fs::path(file).filename(), "walk_1.rec");
  EXPECT_EQ(server_.stop(), 0);

  const fs::path out = dir_ / "export";
  const CliResult ex = run_cli("take export " + file + " -o " + out.string() + " --weights " + kWeights.string());
  ASSERT_EQ(ex.exit_code, 0) << ex.output;
  for (const char* ext : {".sensors.npz", ".result.npz", ".bvh", ".amass.npz"})
    ASSERT_TRUE(fs::exists(out / ("walk_1" + std::string(ext)))) << ext << "\n" << ex.output;

  // The sensor file through `run`: the live poses bit for bit.
  const CliResult run = run_cli("run " + (out / "walk_1.sensors.npz").string() + " --live -q --weights " +
                                kWeights.string() + " -o " + (dir_ / "run.npz").string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::vector<float> live_pose = f32(out / "walk_1.result.npz", "pose"), run_pose = f32(dir_ / "run.npz", "pose");
  const std::vector<float> live_tran = f32(out / "walk_1.result.npz", "tran"), run_tran = f32(dir_ / "run.npz", "tran");
  ASSERT_EQ(live_pose.size(), static_cast<std::size_t>(kClipFrames) * 24 * 9);
  EXPECT_TRUE(live_pose == run_pose) << "run on the exported sensors differs from the live poses";
  EXPECT_TRUE(live_tran == run_tran);
  EXPECT_EQ(io::read_npz(out / "walk_1.sensors.npz").at("t_ns").shape[0], kClipFrames);

  // `replay -o` writes the same poses as a result file.
  const CliResult rp = run_cli("replay " + file + " --weights " + kWeights.string() + " -o " + (dir_ / "replay.npz").string());
  ASSERT_EQ(rp.exit_code, 0) << rp.output;
  EXPECT_NE(rp.output.find("bit-exact"), std::string::npos) << rp.output;
  EXPECT_TRUE(f32(dir_ / "replay.npz", "pose") == live_pose);
  EXPECT_TRUE(f32(dir_ / "replay.npz", "tran") == live_tran);
  EXPECT_EQ(io::read_npz(dir_ / "replay.npz").at("contact").shape, (std::vector<std::int64_t>{kClipFrames, 2}));
  // ... which the library's result reader (fusion::read_result) takes like run's: convert reads it.
  const CliResult cv = run_cli("convert " + (dir_ / "replay.npz").string() + " -o " + (dir_ / "replay.bvh").string());
  EXPECT_EQ(cv.exit_code, 0) << cv.output;

  // The BVH in assimp: it opens, and its animation has the take's frame count.
  if (run_command("command -v assimp > /dev/null").exit_code == 0) {
    const CliResult info = run_command("assimp info " + (out / "walk_1.bvh").string() + " 2>&1");
    EXPECT_EQ(info.exit_code, 0) << info.output;
    EXPECT_NE(info.output.find("Animations:         1"), std::string::npos) << info.output;
    const fs::path xml = dir_ / "dump.xml";
    ASSERT_EQ(run_command("assimp dump " + (out / "walk_1.bvh").string() + " " + xml.string() + " -x 2>&1").exit_code, 0);
    EXPECT_NE(testing::slurp(xml).find("<PositionKeyList num=\"" + std::to_string(kClipFrames) + "\">"), std::string::npos)
        << "assimp's animation keys";
  }
  // The AMASS file in `robustcap info`: the take's duration.
  const CliResult amass = run_cli("info " + (out / "walk_1.amass.npz").string());
  ASSERT_EQ(amass.exit_code, 0) << amass.output;
  EXPECT_NE(amass.output.find("frames: " + std::to_string(kClipFrames)), std::string::npos) << amass.output;
  EXPECT_NE(amass.output.find("fps: 60"), std::string::npos) << amass.output;
  EXPECT_NE(amass.output.find("lowest_sole_m: 0.0000"), std::string::npos) << "on the floor: " << amass.output;

  // --refine: the refined motion beside the live one, the same as `refine` on the exported files.
  const fs::path refined = dir_ / "refined";
  // The simulator sends keypoints on the z = 1 plane, without K: refused before anything is written,
  // then given its camera (spec 6.7: f = 1000 px, 1920 x 1080).
  const CliResult no_k = run_cli("take export " + file + " -o " + refined.string() + " --weights " + kWeights.string() + " --refine");
  EXPECT_EQ(no_k.exit_code, 2) << no_k.output;
  EXPECT_NE(no_k.output.find("--K"), std::string::npos) << no_k.output;
  EXPECT_FALSE(fs::exists(refined / "walk_1.sensors.npz"));
  const std::string K = " --K 1000,1000,960,540";
  const CliResult rf = run_cli("take export " + file + " -o " + refined.string() + " --weights " + kWeights.string() + " --refine" + K);
  ASSERT_EQ(rf.exit_code, 0) << rf.output;
  for (const char* ext : {".sensors.npz", ".result.npz", ".bvh", ".amass.npz", ".refined.result.npz", ".refined.bvh",
                          ".refined.amass.npz"})
    ASSERT_TRUE(fs::exists(refined / ("walk_1" + std::string(ext)))) << ext << "\n" << rf.output;
  EXPECT_NE(rf.output.find("reprojection"), std::string::npos) << rf.output;
  const std::vector<float> refined_pose = f32(refined / "walk_1.refined.result.npz", "pose");
  ASSERT_EQ(refined_pose.size(), live_pose.size());
  EXPECT_FALSE(refined_pose == live_pose) << "the refinement did not move the take";
  const CliResult again = run_cli("refine -q " + (refined / "walk_1.sensors.npz").string() + " " +
                                  (refined / "walk_1.result.npz").string() + " -o " + (dir_ / "again.npz").string() + K);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_TRUE(f32(dir_ / "again.npz", "pose") == refined_pose);
  const CliResult refined_amass = run_cli("info " + (refined / "walk_1.refined.amass.npz").string());
  EXPECT_NE(refined_amass.output.find("frames: " + std::to_string(kClipFrames)), std::string::npos) << refined_amass.output;

  // A cut: 0.5 s to 1.5 s is frames 30..89 of the live poses.
  const fs::path cut = dir_ / "cut";
  const CliResult c = run_cli("take export " + file + " -o " + cut.string() + " --weights " + kWeights.string() +
                              " --from 0.5 --to 1.5 -q");
  ASSERT_EQ(c.exit_code, 0) << c.output;
  const std::vector<float> cut_pose = f32(cut / "walk_1.result.npz", "pose");
  ASSERT_EQ(cut_pose.size(), 60u * 24 * 9);
  EXPECT_TRUE(std::equal(cut_pose.begin(), cut_pose.end(), live_pose.begin() + 30 * 24 * 9));

  // Bad input: other weights than the take's (the bundled model), a cut past the end, a file that is
  // no take.
  const CliResult other = run_cli("take export " + file + " -o " + (dir_ / "x").string());
  EXPECT_EQ(other.exit_code, 2) << other.output;
  EXPECT_NE(other.output.find("other weights"), std::string::npos) << other.output;
  const CliResult late = run_cli("take export " + file + " -o " + (dir_ / "y").string() + " --weights " +
                                 kWeights.string() + " --from 9");
  EXPECT_EQ(late.exit_code, 2) << late.output;
  EXPECT_NE(late.output.find("none in the cut"), std::string::npos) << late.output;
  std::ofstream(dir_ / "no.rec") << "hello";
  const CliResult foreign = run_cli("take export " + (dir_ / "no.rec").string() + " -o " + (dir_ / "z").string());
  EXPECT_EQ(foreign.exit_code, 2) << foreign.output;
  EXPECT_NE(foreign.output.find("expected a robustcap recording"), std::string::npos) << foreign.output;
}

TEST_F(TakeCli, ListShowsThreeTakesAndNamesTheFilesThatAreNot) {
  ASSERT_TRUE(start_server()) << server_.errors();
  std::uint64_t total = 0;
  record("squat", 30, total);
  record("squat", 45, total);  // the name is taken: squat-2
  record("", 60, total);       // no name: take-YYYYMMDD-HHMMSS
  EXPECT_EQ(server_.stop(), 0);
  std::ofstream(dir_ / "takes" / "notes.txt") << "not a take\n";
  std::ofstream(dir_ / "takes" / "broken.rec") << "RCAPREC1garbage";
  const CliResult list = run_cli("take list " + (dir_ / "takes").string());
  ASSERT_EQ(list.exit_code, 0) << list.output;
  std::printf("%s", list.output.c_str());
  for (const char* row : {"squat ", "squat-2 ", "take-"}) EXPECT_NE(list.output.find(row), std::string::npos) << row;
  EXPECT_NE(list.output.find("0.50s"), std::string::npos) << list.output;  // 30 poses
  EXPECT_NE(list.output.find("0.75s"), std::string::npos) << list.output;  // 45
  EXPECT_NE(list.output.find("1.00s"), std::string::npos) << list.output;  // 60
  EXPECT_NE(list.output.find("notes.txt                    unreadable: "), std::string::npos) << list.output;
  EXPECT_NE(list.output.find("broken.rec                   unreadable: "), std::string::npos) << list.output;
  EXPECT_NE(list.output.find("3 take(s), 2 unreadable"), std::string::npos) << list.output;
  EXPECT_EQ(run_cli("take list " + (dir_ / "nowhere").string()).exit_code, 2);
}

TEST_F(TakeCli, AServerKilledMidTakeExportsEveryFrameUpToTheLast100Ms) {
  const fs::path clip = testing::repeated_bvh(kClip, dir_ / "long.bvh", 4);  // 8 s
  ASSERT_TRUE(start_server()) << server_.errors();
  const auto started = take(R"({"action":"start","name":"crash"})");
  const std::string file = started["file"].get<std::string>();
  std::thread sim([&] {
    (void)run_cli("simulate " + clip.string() + " --to 127.0.0.1:" + std::to_string(udp_) + " -q --seed 2");
  });
  // About 3 s into the take (180 poses at 60 Hz), kill -9.
  ASSERT_TRUE(wait_for_poses(180));
  const std::int64_t killed_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  server_.kill_now();
  sim.join();  // it keeps sending into the void until the clip ends

  const fs::path out = dir_ / "export";
  const CliResult ex = run_cli("take export " + file + " -o " + out.string() + " --weights " + kWeights.string());
  ASSERT_EQ(ex.exit_code, 0) << ex.output;
  const io::NpzFile sensors = io::read_npz(out / "crash.sensors.npz");
  const std::vector<std::int64_t> t_ns = sensors.at("t_ns").to_i64();
  ASSERT_GE(t_ns.size(), 180u);
  // The simulator stamps each frame with the wall clock it is sent at: every frame sent more than
  // 100 ms before the kill is in the export, and the frames are consecutive from the first.
  std::printf("exported %zu frames; the last sent %.1f ms before the kill\n", t_ns.size(),
              (killed_ns - t_ns.back()) * 1e-6);
  EXPECT_LE(killed_ns - t_ns.back(), 100'000'000) << "frames lost before the kill";
  for (std::size_t k = 1; k < t_ns.size(); ++k)
    ASSERT_NEAR(static_cast<double>(t_ns[k] - t_ns[k - 1]), 1e9 / 60.0, 1e6) << "frame " << k;
  EXPECT_EQ(f32(out / "crash.result.npz", "pose").size(), t_ns.size() * 24 * 9);
}

}  // namespace
}  // namespace robustcap
