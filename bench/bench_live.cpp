// Packet-to-pose latency of `robustcap serve` on loopback: one binary IMU packet sent over UDP until
// the server has produced its pose (the time a VMC or viewer client would see it, minus its own
// network hop). Reports the median and p99 of the per-frame latencies as counters.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <random>
#include <vector>

#include "robustcap/live/packets.h"
#include "robustcap/live/server.h"
#include "robustcap/live/simulated_rig.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace {

using namespace robustcap;

void BM_PacketToPose(benchmark::State& state) {
  const auto weights = fusion::MethodWeights::load(std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt");
  const body::BodyModel body = body::BodyModel::default_body();
  synth::WalkOptions wo;
  wo.frames = 600;
  const motion::Motion m = synth::make_walking_motion(wo);
  std::mt19937_64 rng(1);
  synth::PosedSequence posed;
  synth::pose_sequence(body, m, posed);
  const auto cam = synth::random_camera(synth::RandomCameraOptions{}, posed.joints, posed.joints[0], rng);
  synth::SensorSequence seq;
  synth::synthesize_sensors(body, m, cam, {}, nullptr, synth::SensorSynthesisOptions{}, rng, seq);

  live::ServerOptions so;
  so.udp_port = 0;
  so.http_port = -1;
  so.unity_port = -1;
  so.quiet = true;
  live::Server server(weights, body, std::nullopt, live::EngineOptions{}, so);
  server.start();
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<std::uint16_t>(server.udp_port()));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::vector<std::uint8_t> buf(1024);
  live::Packet p;
  p.camera_R_model = cam.camera_R_world;
  ::sendto(fd, buf.data(), live::encode_session_binary(p, buf), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  std::vector<double> latencies_us;
  int t = 0;
  for (auto _ : state) {
    const int f = t++ % seq.frames;
    live::fill_frame_packet(seq, f, p);
    const std::size_t nk = live::encode_keypoints_binary(p, buf);
    ::sendto(fd, buf.data(), nk, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
    const std::size_t n = live::encode_imu_binary(p, buf);
    const std::uint64_t before = server.counters().poses.load();
    const auto start = std::chrono::steady_clock::now();
    ::sendto(fd, buf.data(), n, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
    while (server.counters().poses.load() == before) {
    }
    latencies_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count());
  }
  ::close(fd);
  server.stop();
  std::sort(latencies_us.begin(), latencies_us.end());
  if (!latencies_us.empty()) {
    state.counters["median_us"] = latencies_us[latencies_us.size() / 2];
    state.counters["p99_us"] = latencies_us[std::min(latencies_us.size() - 1, latencies_us.size() * 99 / 100)];
  }
}
BENCHMARK(BM_PacketToPose)->Iterations(2000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
