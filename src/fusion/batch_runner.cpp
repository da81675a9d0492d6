#include "robustcap/fusion/batch_runner.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <optional>
#include <thread>

#include "recording_frames.h"
#include "robustcap/fusion/estimator_batch.h"

namespace robustcap::fusion {
namespace {

// Recording i: into `storage` (and returned) or, for recordings already in memory, returned as is.
using Loader = std::function<const SensorRecording&(int index, SensorRecording& storage)>;

// What the workers share. The counters under `mutex` are those the failure and progress callbacks read.
struct Run {
  Run(const MethodWeights& w, const body::BodyModel& b, const EstimatorOptions& o, const BatchSequences& s,
      const BatchRunOptions& r, const Loader& l, int workers)
      : weights(w), body(b), options(o), sequences(s), run_options(r), loader(l), in_flight(static_cast<std::size_t>(workers)) {}

  const MethodWeights& weights;
  const body::BodyModel& body;
  const EstimatorOptions& options;
  const BatchSequences& sequences;
  const BatchRunOptions& run_options;
  const Loader& loader;
  std::atomic<int> next{0};
  std::atomic<std::int64_t> frames_done{0};
  std::mutex mutex;
  int finished = 0;
  int failed = 0;
  std::vector<double> in_flight;  // per worker: its sequences' frames done over their lengths
  std::exception_ptr callback_error;  // the first exception of a failed or progress callback
  bool reported_all = false;          // the progress of the finished run went out

  void report_failure(int index, ErrorKind kind, std::string message) {
    const std::lock_guard lock(mutex);
    ++finished;
    ++failed;
    if (!sequences.failed || callback_error) return;
    try {
      sequences.failed(SequenceFailure{index, kind, std::move(message)});
    } catch (...) {
      callback_error = std::current_exception();
      next = sequences.count;  // stop handing out sequences
    }
  }

  void report_progress(int worker, double worker_in_flight) {
    const std::lock_guard lock(mutex);
    in_flight[static_cast<std::size_t>(worker)] = worker_in_flight;
    if (!run_options.progress || callback_error || reported_all) return;
    reported_all = finished == sequences.count;
    BatchProgress p;
    p.sequences = sequences.count;
    p.finished = finished;
    p.failed = failed;
    p.frames_done = frames_done;
    double sum = finished;
    for (const double x : in_flight) sum += x;
    p.fraction = sequences.count > 0 ? std::min(1.0, sum / sequences.count) : 1.0;
    try {
      run_options.progress(p);
    } catch (...) {
      callback_error = std::current_exception();
      next = sequences.count;
    }
  }
};

// One sequence in flight.
struct Slot {
  int index = -1;  // -1: empty
  const SensorRecording* recording = nullptr;
  SensorRecording storage;
  SequenceResult result;
  std::optional<Estimator> estimator;
  int t = 0;
};

class Worker {
 public:
  Worker(Run& run, int id, int slots)
      : run_(run), id_(id), batch_(slots, /*defer_vision_updater=*/true), slots_(static_cast<std::size_t>(slots)), streams_(slots_.size()),
        frames_(slots_.size()), frame_options_(slots_.size()), estimates_(slots_.size()), statuses_(slots_.size()),
        slot_of_(slots_.size()) {}

  void operator()() {
    for (Slot& s : slots_) fill(s);
    for (int steps = 1;; ++steps) {
      std::size_t n = 0;
      for (std::size_t k = 0; k < slots_.size(); ++k) {
        Slot& s = slots_[k];
        if (s.index < 0) continue;
        detail::load_frame(*s.recording, s.t, frames_[n]);
        detail::frame_setup(*s.estimator, *s.recording, s.t, frame_options_[n]);
        streams_[n] = &*s.estimator;
        slot_of_[n] = k;
        ++n;
      }
      if (n == 0) break;
      batch_.step(std::span(streams_.data(), n), std::span(frames_.data(), n), std::span(frame_options_.data(), n),
                  std::span(estimates_.data(), n), std::span(statuses_.data(), n));
      std::int64_t stepped = 0;
      bool finished_one = false;
      for (std::size_t j = 0; j < n; ++j) {
        Slot& s = slots_[slot_of_[j]];
        if (!statuses_[j].ok()) {
          run_.report_failure(s.index, statuses_[j].kind(), detail::frame_error(*s.recording, s.t, statuses_[j]));
          fill(s);
          continue;
        }
        detail::store_frame(estimates_[j], s.t, s.result);
        ++stepped;
        if (++s.t == s.recording->frames) {
          finished_one |= complete(s);
          fill(s);
        }
      }
      run_.frames_done += stepped;
      if (finished_one || steps % run_.run_options.progress_every_steps == 0) run_.report_progress(id_, in_flight());
    }
    run_.report_progress(id_, 0.0);
  }

 private:
  double in_flight() const {
    double sum = 0;
    for (const Slot& s : slots_)
      if (s.index >= 0) sum += static_cast<double>(s.t) / s.recording->frames;
    return sum;
  }

  // Hands the result on; true when it was taken (false: reported as a failure).
  bool complete(Slot& s) {
    try {
      if (run_.sequences.done) run_.sequences.done(s.index, s.result);
    } catch (const Error& e) {
      run_.report_failure(s.index, e.kind(), e.what());
      return false;
    } catch (const std::exception& e) {
      run_.report_failure(s.index, ErrorKind::kIo, e.what());
      return false;
    }
    const std::lock_guard lock(run_.mutex);
    ++run_.finished;
    return true;
  }

  // The next sequence into the slot, or the slot left empty when none is left.
  void fill(Slot& s) {
    for (;;) {
      s.index = -1;
      const int i = run_.next.fetch_add(1);
      if (i >= run_.sequences.count) return;
      try {
        s.recording = &run_.loader(i, s.storage);
        detail::check_recording_arrays(*s.recording);
        s.estimator.emplace(run_.weights, run_.body, run_.options);
        detail::start_sequence(*s.estimator, *s.recording);
        detail::start_result(*s.recording, s.result);
      } catch (const Error& e) {
        run_.report_failure(i, e.kind(), e.what());
        continue;
      } catch (const std::exception& e) {
        run_.report_failure(i, ErrorKind::kIo, e.what());
        continue;
      }
      s.index = i;
      s.t = 0;
      if (s.recording->frames > 0) return;
      if (complete(s)) run_.report_progress(id_, in_flight());  // nothing to step
    }
  }

  Run& run_;
  int id_;
  EstimatorBatch batch_;
  std::vector<Slot> slots_;
  // The lockstep step's streams, compacted over the slots in flight.
  std::vector<Estimator*> streams_;
  std::vector<SensorFrame> frames_;
  std::vector<FrameOptions> frame_options_;
  std::vector<Estimate> estimates_;
  std::vector<Status> statuses_;
  std::vector<std::size_t> slot_of_;
};

int run_batched(const MethodWeights& weights, const body::BodyModel& body, const EstimatorOptions& options,
                const BatchSequences& sequences, const BatchRunOptions& run_options, const Loader& loader) {
  run_options.validate();
  options.validate();
  if (sequences.count <= 0) return 0;
  const int hardware = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const int threads = std::min(run_options.threads > 0 ? run_options.threads : hardware, sequences.count);
  // An even share per worker, so that a short list does not all land in the first worker's batch.
  const int slots = std::min(run_options.batch, (sequences.count + threads - 1) / threads);
  Run run(weights, body, options, sequences, run_options, loader, threads);
  std::vector<Worker> workers;
  workers.reserve(static_cast<std::size_t>(threads));
  for (int w = 0; w < threads; ++w) workers.emplace_back(run, w, slots);
  if (threads == 1) {
    workers.front()();
  } else {
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(threads));
    for (Worker& w : workers) pool.emplace_back(std::ref(w));
    for (std::thread& t : pool) t.join();
  }
  if (run.callback_error) std::rethrow_exception(run.callback_error);
  return run.failed;
}

}  // namespace

void BatchRunOptions::validate() const {
  if (threads < 0) throw Error(ErrorKind::kUsage, "batch run: threads is " + std::to_string(threads) + ", expected >= 0 (0: all cores)");
  if (batch < 1) throw Error(ErrorKind::kUsage, "batch run: batch is " + std::to_string(batch) + ", expected >= 1");
  if (progress_every_steps < 1)
    throw Error(ErrorKind::kUsage, "batch run: progress_every_steps is " + std::to_string(progress_every_steps) + ", expected >= 1");
}

int run_sequences(const MethodWeights& weights, const body::BodyModel& body, const EstimatorOptions& options,
                  const BatchSequences& sequences, const BatchRunOptions& run_options) {
  const Loader loader = [&sequences](int index, SensorRecording& storage) -> const SensorRecording& {
    storage = sequences.load(index);
    return storage;
  };
  return run_batched(weights, body, options, sequences, run_options, loader);
}

std::vector<SequenceResult> run_sequences(const MethodWeights& weights, const body::BodyModel& body,
                                          const EstimatorOptions& options, std::span<const SensorRecording> recordings,
                                          const BatchRunOptions& run_options) {
  std::vector<SequenceResult> results(recordings.size());
  std::optional<SequenceFailure> first_failure;
  BatchSequences sequences;
  sequences.count = static_cast<int>(recordings.size());
  sequences.done = [&results](int index, SequenceResult& result) { results[static_cast<std::size_t>(index)] = std::move(result); };
  sequences.failed = [&first_failure](const SequenceFailure& f) {
    if (!first_failure || f.index < first_failure->index) first_failure = f;
  };
  const Loader loader = [recordings](int index, SensorRecording&) -> const SensorRecording& {
    return recordings[static_cast<std::size_t>(index)];
  };
  run_batched(weights, body, options, sequences, run_options, loader);
  if (first_failure) throw Error(first_failure->kind, first_failure->message);
  return results;
}

}  // namespace robustcap::fusion
