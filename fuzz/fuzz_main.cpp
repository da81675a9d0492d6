// A mutation-fuzzing driver for the fuzz targets when they are not built with libFuzzer (GCC, or
// the CTest runs): it calls the target's LLVMFuzzerTestOneInput on every seed file, then on
// `--mutations N` seeded random mutations of each (bit flips, interesting bytes and integers,
// insertions, erasures, truncations, duplicated and spliced ranges). A crash, an abort or an
// escaped exception fails the run; the input that caused it is written to
// fuzz-<target>-crash.bin in the working directory first, so it can be replayed; so does an input
// that runs longer than --timeout seconds (a hang):
//
//   build/fuzz/fuzz_packet fuzz/corpus/packet                      # the seeds only
//   build/fuzz/fuzz_packet --mutations 20000 --seed 7 fuzz/corpus/packet
//   build/fuzz/fuzz_packet fuzz-packet-crash.bin                   # replay one input
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<std::uint8_t>;

// The input being run, for the crash handler (which may only use async-signal-safe calls).
const std::uint8_t* g_input = nullptr;
std::size_t g_input_size = 0;
char g_crash_path[256] = "fuzz-crash.bin";
unsigned g_time_limit_s = 10;  // per input

void write_current_input() {
  const int fd = ::open(g_crash_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return;
  std::size_t done = 0;
  while (g_input != nullptr && done < g_input_size) {
    const ssize_t n = ::write(fd, g_input + done, g_input_size - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  ::close(fd);
}

void on_timeout(int) {
  write_current_input();
  const char message[] = "fuzz: one input ran longer than the time limit (a hang); the input is in the crash file\n";
  (void)!::write(2, message, sizeof message - 1);
  ::_exit(1);
}

void on_fatal_signal(int sig) {
  write_current_input();
  const char message[] = "fuzz: crashed; the input is in the crash file named above\n";
  (void)!::write(2, message, sizeof message - 1);
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

void run_one(const Bytes& input) {
  g_input = input.data();
  g_input_size = input.size();
  ::alarm(g_time_limit_s);
  try {
    LLVMFuzzerTestOneInput(input.data(), input.size());
    ::alarm(0);
  } catch (const std::exception& e) {
    write_current_input();
    std::fprintf(stderr, "fuzz: an exception escaped the target: %s\n", e.what());
    std::exit(1);
  } catch (...) {
    write_current_input();
    std::fprintf(stderr, "fuzz: an exception of unknown type escaped the target\n");
    std::exit(1);
  }
}

// One random edit of `b` (which may be empty); `other` is another seed for splicing.
void mutate_once(Bytes& b, const Bytes& other, std::mt19937_64& rng) {
  auto pick = [&](std::size_t n) { return n == 0 ? std::size_t{0} : static_cast<std::size_t>(rng() % n); };
  static constexpr std::uint8_t kBytes[] = {0x00, 0x01, 0x7F, 0x80, 0xFF, '0', '9', '-', '.', 'e', ',', '[', ']',
                                            '{', '}', '"', ':', '\n', ' '};
  static constexpr std::uint64_t kIntegers[] = {0, 1, 0x7F, 0x80, 0xFF, 0x7FFF, 0xFFFF, 0x7FFFFFFF, 0xFFFFFFFF,
                                                0x80000000, 0x7FFFFFFFFFFFFFFF, 0xFFFFFFFFFFFFFFFF, 1u << 20, 1u << 30};
  switch (rng() % 9) {
    case 0:  // flip one bit
      if (!b.empty()) b[pick(b.size())] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
      break;
    case 1:  // one byte to an interesting value
      if (!b.empty()) b[pick(b.size())] = kBytes[pick(std::size(kBytes))];
      break;
    case 2:  // one byte to a random value
      if (!b.empty()) b[pick(b.size())] = static_cast<std::uint8_t>(rng());
      break;
    case 3: {  // an interesting little-endian integer of 1, 2, 4 or 8 bytes
      const std::size_t width = std::size_t{1} << (rng() % 4);
      if (b.size() < width) break;
      const std::uint64_t v = kIntegers[pick(std::size(kIntegers))];
      const std::size_t at = pick(b.size() - width + 1);
      for (std::size_t k = 0; k < width; ++k) b[at + k] = static_cast<std::uint8_t>(v >> (8 * k));
      break;
    }
    case 4: {  // insert 1-16 random bytes
      const std::size_t at = pick(b.size() + 1), n = 1 + rng() % 16;
      Bytes ins(n);
      for (auto& x : ins) x = static_cast<std::uint8_t>(rng());
      b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), ins.begin(), ins.end());
      break;
    }
    case 5: {  // erase a range
      if (b.empty()) break;
      const std::size_t at = pick(b.size()), n = 1 + pick(std::min<std::size_t>(b.size() - at, 64));
      b.erase(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + n));
      break;
    }
    case 6:  // truncate
      b.resize(pick(b.size() + 1));
      break;
    case 7: {  // duplicate a range in place
      if (b.empty()) break;
      const std::size_t at = pick(b.size()), n = 1 + pick(std::min<std::size_t>(b.size() - at, 64));
      const Bytes copy(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + n));
      b.insert(b.begin() + static_cast<std::ptrdiff_t>(pick(b.size() + 1)), copy.begin(), copy.end());
      break;
    }
    default: {  // splice: our head, the other seed's tail
      if (other.empty()) break;
      const std::size_t cut = pick(b.size() + 1), from = pick(other.size());
      b.resize(cut);
      b.insert(b.end(), other.begin() + static_cast<std::ptrdiff_t>(from), other.end());
      break;
    }
  }
}

Bytes read_file(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

// --help prints to stdout and exits 0; a usage error prints to stderr and exits 2.
int usage(const char* program, bool asked) {
  std::fprintf(asked ? stdout : stderr,
               "usage: %s [--mutations N] [--seed S] [--timeout SECONDS] SEED_FILE_OR_DIR...\n"
               "  Runs the fuzz target on every seed file (directories are read recursively), then on N\n"
               "  seeded random mutations of the seeds in turn (default 0; seed S, default 1). A crash,\n"
               "  or one input running longer than SECONDS (default 10: a hang), writes the input to\n"
               "  fuzz-<target>-crash.bin and fails.\n",
               program);
  return asked ? 0 : 2;
}

}  // namespace

int main(int argc, char** argv) {
  long mutations = 0;
  std::uint64_t seed = 1;
  std::vector<fs::path> paths;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if ((arg == "--mutations" || arg == "--seed" || arg == "--timeout") && i + 1 < argc) {
      char* end = nullptr;
      const unsigned long long v = std::strtoull(argv[++i], &end, 10);
      if (end == nullptr || *end != '\0') return usage(argv[0], false);
      if (arg == "--mutations") {
        mutations = static_cast<long>(v);
      } else if (arg == "--timeout") {
        g_time_limit_s = static_cast<unsigned>(std::max<unsigned long long>(v, 1));
      } else {
        seed = v;
      }
    } else if (arg == "--help" || arg == "-h") {
      return usage(argv[0], true);
    } else if (arg.starts_with("--")) {
      return usage(argv[0], false);
    } else {
      paths.emplace_back(arg);
    }
  }
  if (paths.empty()) return usage(argv[0], false);

  const std::string target = fs::path(argv[0]).filename().string();
  std::snprintf(g_crash_path, sizeof g_crash_path, "%s-crash.bin", target.c_str());
  for (int sig : {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL}) std::signal(sig, on_fatal_signal);
  std::signal(SIGALRM, on_timeout);

  std::vector<Bytes> seeds;
  for (const fs::path& p : paths) {
    if (fs::is_directory(p)) {
      std::vector<fs::path> files;
      for (const auto& e : fs::recursive_directory_iterator(p))
        if (e.is_regular_file()) files.push_back(e.path());
      std::sort(files.begin(), files.end());  // a fixed order: the same seed gives the same run
      for (const auto& f : files) seeds.push_back(read_file(f));
    } else if (fs::is_regular_file(p)) {
      seeds.push_back(read_file(p));
    } else {
      std::fprintf(stderr, "%s: %s: no such file or directory\n", target.c_str(), p.string().c_str());
      return 2;
    }
  }
  if (seeds.empty()) {
    std::fprintf(stderr, "%s: no seed files\n", target.c_str());
    return 2;
  }

  for (const Bytes& s : seeds) run_one(s);
  std::mt19937_64 rng(seed);
  long runs = static_cast<long>(seeds.size());
  for (long m = 0; m < mutations; ++m) {
    const std::size_t i = static_cast<std::size_t>(m) % seeds.size();
    Bytes input = seeds[i];
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) mutate_once(input, seeds[rng() % seeds.size()], rng);
    run_one(input);
    ++runs;
  }
  std::printf("%s: %ld inputs (%zu seeds, %ld mutations), no crash\n", target.c_str(), runs, seeds.size(), mutations);
  return 0;
}
