#pragma once
// Many recorded sequences through the estimator in lockstep, for offline throughput (`robustcap run
// DIR -o OUT_DIR`, `eval --dataset`): each worker thread keeps up to `batch` sequences in flight and
// steps them together with an EstimatorBatch (one weight pass per network serves them all); a
// sequence that ends hands its slot to the next one. The weights and the body are shared read-only.
//
// Every sequence runs on a fresh Estimator as run_sequence would (reset, its gravity, first_frame and
// first_tran on frame 0, per-frame gravity), so its SequenceResult is bit for bit run_sequence's.
//
// Offline code: allocates per sequence (its arrays, its estimator), never per frame, and reports a
// failing sequence without stopping the others.
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator_options.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::fusion {

// Where a batched run stands, for a progress bar.
struct BatchProgress {
  int sequences = 0;             // in the run
  int finished = 0;              // done or failed
  int failed = 0;
  std::int64_t frames_done = 0;  // stepped so far
  // Of the whole run, counting each sequence in flight by its frames done over its length.
  double fraction = 0;
};

struct BatchRunOptions {
  int threads = 0;                 // worker threads; 0: one per hardware thread
  int batch = nn::kMaxStepBatch;   // sequences in lockstep per thread (>= 1)
  // Called from the workers, one call at a time, after every `progress_every_steps` lockstep steps
  // of a worker and whenever a sequence finishes; may be empty.
  std::function<void(const BatchProgress&)> progress;
  int progress_every_steps = 30;
  // Throws robustcap::Error(kUsage) when threads < 0, batch < 1 or progress_every_steps < 1.
  void validate() const;
};

// A sequence that could not be run: the index, the kind and the message (the file, frame and entry,
// as run_sequence throws it).
struct SequenceFailure {
  int index = 0;
  ErrorKind kind = ErrorKind::kValue;
  std::string message;
};

// The sequences 0..count-1 as the workers ask for them: `load(i)` returns recording i (it may throw;
// then sequence i fails with that error), `done(i, result)` receives its result (it may move from
// it; if it throws, sequence i fails), `failed(failure)` hears of each failed sequence. load and done
// are called from the worker threads concurrently for different indices; failed and the progress
// callback one call at a time. The count of sequences that failed is returned.
struct BatchSequences {
  int count = 0;
  std::function<SensorRecording(int index)> load;
  std::function<void(int index, SequenceResult& result)> done;
  std::function<void(const SequenceFailure& failure)> failed;
};
int run_sequences(const MethodWeights& weights, const body::BodyModel& body, const EstimatorOptions& options,
                  const BatchSequences& sequences, const BatchRunOptions& run_options = {});

// In memory: results[i] of recordings[i]. Throws the failure of the lowest index, as robustcap::Error
// (what run_sequence on that recording throws), when any fails.
std::vector<SequenceResult> run_sequences(const MethodWeights& weights, const body::BodyModel& body,
                                          const EstimatorOptions& options, std::span<const SensorRecording> recordings,
                                          const BatchRunOptions& run_options = {});

}  // namespace robustcap::fusion
