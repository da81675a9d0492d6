// Cold start: from nothing to the first estimator step with a paper-width checkpoint (spec §3.5
// widths, random float32 weights: 254 MB, of which a step reads 243), from .safetensors and from the
// authors' .pt format.
//
// The checkpoint is written once per run to a temporary folder: the .safetensors by robustcap's
// writer, the .pt by torch.save itself (bench/write_torch_checkpoint.py, the interpreter CMake
// found), so the .pt has the layout torch gives the authors' file. Each measured start runs in a
// fresh process (this binary, re-executed with --cold-start-child), because peak memory is a
// whole-process figure and a start inside the benchmark process would inherit its heap:
//   BM_ColdStart/first_frame/<format>: MethodWeights::load + the built-in body + Estimator
//     construction + one step, timed inside the child (manual time; page cache warm); process_s is
//     the child's whole life (exec to exit); peak_x_weights is the child's VmHWM over the weights'
//     float32 bytes (the target: at most 1.3).
//   BM_ColdStart/read_file/<format>: the baseline, the file's bytes read once with read() into a
//     fresh buffer (page cache warm). first_frame reports x_read = its time over this baseline,
//     measured again right after its own loop so both see the same machine load.
// On a VM, memory a process has not touched recently can cost several times more to fault in than
// memory just freed by another (the host backs it again); the children run back to back, as the
// read baseline does, so both see the same state.
//
//   build/bench/bench_cold_start --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "paper_weights.h"
#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"

extern char** environ;

namespace {

using namespace robustcap;
namespace fs = std::filesystem;

constexpr std::string_view kChildFlag = "--cold-start-child";

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// VmHWM (peak resident set) of this process, bytes; 0 if /proc is not there.
std::int64_t peak_rss_bytes() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::atoll(line.c_str() + 6) * 1024;
  }
  return 0;
}

// A plausible frame: a person in front of the camera, upright, IMUs near identity.
fusion::SensorFrame make_frame() {
  fusion::SensorFrame f;
  for (int n = 0; n < body::kNumLandmarks; ++n) f.kp2d[n] = {0.01f * (n % 5), -0.1f + 0.2f * n / 33.0f, 0.9f};
  const math::Mat3f upright = math::Vec3f(1.0f, -1.0f, -1.0f).asDiagonal();  // body Y-up in the camera's Y-down
  for (int i = 0; i < body::kNumImus; ++i) f.camera_R_bone[i] = upright;
  return f;
}

// The measured start, in the child: prints "total_s load_s peak_rss_bytes" on stdout.
int child_main(const char* weights_path) {
  try {
    const double t0 = now_s();
    const fusion::MethodWeights weights = fusion::MethodWeights::load(weights_path);
    const double t1 = now_s();
    const body::BodyModel body = body::BodyModel::default_body();
    fusion::Estimator estimator(weights, body);
    fusion::FrameOptions first;
    first.first_frame = true;
    fusion::Estimate estimate;
    const Status st = estimator.step(make_frame(), first, estimate);
    const double t2 = now_s();
    if (!st.ok()) {
      std::fprintf(stderr, "cold start child: the first step failed: %s\n", std::string(st.message()).c_str());
      return 1;
    }
    std::printf("%.9f %.9f %lld\n", t2 - t0, t1 - t0, static_cast<long long>(peak_rss_bytes()));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cold start child: %s\n", e.what());
    return 1;
  }
}

// Runs argv (argv[0] a path, or a name looked up in PATH); returns its stdout, or nullopt (with a
// message in `error`) when it cannot start or exits with a failure.
std::optional<std::string> run_process(const std::vector<std::string>& args, std::string& error) {
  int fds[2];
  if (pipe(fds) != 0) {
    error = "pipe failed";
    return std::nullopt;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[1], STDOUT_FILENO);
  posix_spawn_file_actions_addclose(&actions, fds[0]);
  posix_spawn_file_actions_addclose(&actions, fds[1]);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  close(fds[1]);
  if (rc != 0) {
    close(fds[0]);
    error = "cannot start " + args[0] + ": " + std::strerror(rc);
    return std::nullopt;
  }
  std::string out;
  char buffer[4096];
  for (ssize_t n; (n = read(fds[0], buffer, sizeof buffer)) > 0;) out.append(buffer, static_cast<std::size_t>(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    error = args[0] + " failed (status " + std::to_string(status) + ")";
    return std::nullopt;
  }
  return out;
}

// The checkpoint in both formats, written once; removed at exit.
struct Checkpoint {
  fs::path dir;
  fs::path safetensors;
  fs::path pt;
  std::string pt_error;          // why there is no .pt, if there is none
  std::int64_t weight_bytes = 0;  // float32 bytes of all tensors

  Checkpoint() {
    dir = fs::temp_directory_path() / ("robustcap_bench_cold_start_" + std::to_string(getpid()));
    fs::create_directories(dir);
    safetensors = dir / "paper.safetensors";
    {
      const io::TensorMap tensors = bench::paper_tensors();
      for (const auto& [name, t] : tensors) weight_bytes += static_cast<std::int64_t>(t.values.size() * sizeof(float));
      io::write_safetensors(safetensors, tensors, fusion::method_metadata());
    }
    const fs::path target = dir / "paper.pt";
    if (run_process({ROBUSTCAP_BENCH_PYTHON, ROBUSTCAP_BENCH_DIR "/write_torch_checkpoint.py", safetensors.string(),
                     target.string()},
                    pt_error)) {
      pt = target;
    } else {
      pt_error = "no .pt checkpoint (needs torch for " ROBUSTCAP_BENCH_PYTHON "): " + pt_error;
    }
  }
  ~Checkpoint() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

Checkpoint& checkpoint() {
  static Checkpoint c;
  return c;
}

const fs::path* path_of(benchmark::State& state, bool pt) {
  Checkpoint& c = checkpoint();
  if (pt && c.pt.empty()) {
    state.SkipWithError(c.pt_error.c_str());
    return nullptr;
  }
  return pt ? &c.pt : &c.safetensors;
}

// The file's bytes read once into a fresh buffer; seconds.
double read_file_once(const fs::path& path) {
  const double t0 = now_s();
  const int fd = open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return -1;
  struct stat st {};
  fstat(fd, &st);
  const auto size = static_cast<std::size_t>(st.st_size);
  std::unique_ptr<std::uint8_t, decltype(&std::free)> buffer(static_cast<std::uint8_t*>(std::malloc(size)), &std::free);
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = read(fd, buffer.get() + done, size - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  close(fd);
  benchmark::DoNotOptimize(buffer.get());
  const double t1 = now_s();
  return done == size ? t1 - t0 : -1;
}

double median_read_seconds(const fs::path& path, int reps) {
  std::vector<double> t;
  for (int r = 0; r < reps; ++r) t.push_back(read_file_once(path));
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
  return t[t.size() / 2];
}

void BM_ReadFile(benchmark::State& state, bool pt) {
  const fs::path* path = path_of(state, pt);
  if (path == nullptr) return;
  (void)read_file_once(*path);  // page cache warm
  for (auto _ : state) {
    const double s = read_file_once(*path);
    if (s < 0) {
      state.SkipWithError(("cannot read " + path->string()).c_str());
      return;
    }
    state.SetIterationTime(s);
  }
  const auto bytes = static_cast<std::int64_t>(fs::file_size(*path));
  state.SetBytesProcessed(state.iterations() * bytes);
  state.counters["file_MB"] = static_cast<double>(bytes) / 1e6;
}

void BM_FirstFrame(benchmark::State& state, bool pt) {
  const fs::path* path = path_of(state, pt);
  if (path == nullptr) return;
  Checkpoint& c = checkpoint();
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) {
    state.SkipWithError("cannot find this executable (/proc/self/exe)");
    return;
  }
  self[n] = '\0';
  (void)read_file_once(*path);  // page cache warm
  double total = 0, load = 0, process = 0;
  std::int64_t peak = 0;
  for (auto _ : state) {
    std::string error;
    const double t0 = now_s();
    const auto out = run_process({self, std::string(kChildFlag), path->string()}, error);
    const double t1 = now_s();
    double total_s = 0, load_s = 0;
    long long peak_bytes = 0;
    if (!out || std::sscanf(out->c_str(), "%lf %lf %lld", &total_s, &load_s, &peak_bytes) != 3) {
      state.SkipWithError(("the cold start child failed: " + error).c_str());
      return;
    }
    state.SetIterationTime(total_s);
    total += total_s;
    load += load_s;
    process += t1 - t0;
    peak = std::max<std::int64_t>(peak, peak_bytes);
  }
  const double iterations = static_cast<double>(state.iterations());
  const double read_s = median_read_seconds(*path, 5);
  state.counters["load_s"] = load / iterations;
  state.counters["process_s"] = process / iterations;
  state.counters["read_s"] = read_s;
  state.counters["x_read"] = total / iterations / read_s;
  state.counters["weights_MB"] = static_cast<double>(c.weight_bytes) / 1e6;
  state.counters["peak_MB"] = static_cast<double>(peak) / 1e6;
  state.counters["peak_x_weights"] = static_cast<double>(peak) / static_cast<double>(c.weight_bytes);
}

BENCHMARK_CAPTURE(BM_ReadFile, safetensors, false)->Name("BM_ColdStart/read_file/safetensors")->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FirstFrame, safetensors, false)
    ->Name("BM_ColdStart/first_frame/safetensors")
    ->UseManualTime()
    ->Iterations(5)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadFile, pt, true)->Name("BM_ColdStart/read_file/pt")->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FirstFrame, pt, true)
    ->Name("BM_ColdStart/first_frame/pt")
    ->UseManualTime()
    ->Iterations(5)
    ->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  if (argc == 3 && std::string_view(argv[1]) == kChildFlag) return child_main(argv[2]);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
