#pragma once
// Many independent streams stepped in lockstep, one frame each, for offline throughput: every
// network call of the frame is made once for all the streams that need that network at that point
// (nn::step_batch), so one pass over a weight block serves up to nn::kMaxStepBatch streams.
//
// The streams differ: the visual branch runs only when c > conf_lo or on a first frame, rnn6 steps
// twice on a first frame, the vision updater steps rnn6 and rnn4 when c <= conf_lo, the rnn2
// feedback happens once per sequence. A frame's calls come in rounds (src/fusion/estimator_state.h);
// each round gathers the streams that want a network, and the arithmetic between the rounds is the
// code Estimator::step runs. Each stream's Estimate, state and Status are bit for bit those of
// Estimator::step on that stream alone (nn::step_batch gives the bits of step()).
#include <span>
#include <vector>

#include "robustcap/base/status.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::fusion {

class EstimatorBatch {
 public:
  // Buffers for up to `max_streams` streams per step (>= 1; larger batches than nn::kMaxStepBatch
  // run each network in passes of that many). Allocates here, never in step(). Throws
  // robustcap::Error(kUsage) when max_streams < 1.
  //
  // defer_vision_updater: the vision updater's rnn6 and rnn4 steps of a frame (step 19, c <=
  // conf_lo) feed no output of that frame, only the two nets' states, so they may run later: at the
  // stream's next step, in one pass with the other streams' rnn4 and rnn6 calls of that frame (else
  // a stream whose next frame is low would need passes of its own over the two largest networks).
  // Every output of every frame is unchanged; the Estimate's updater_visual_joints_camera is then not
  // written, and the steps pending after a stream's last frame run at its next step() here or alone,
  // or at flush(), or are dropped by reset() (they would only move states it resets).
  explicit EstimatorBatch(int max_streams = nn::kMaxStepBatch, bool defer_vision_updater = false);

  int max_streams() const noexcept { return max_streams_; }

  // Steps streams[k] on frames[k] with frame_options[k] into estimates[k] and sets statuses[k] to
  // what streams[k]->step(frames[k], frame_options[k], estimates[k]) returns: a rejected frame
  // leaves its stream untouched and does not write its estimate, the other streams go on.
  // Every span holds the same count, at most max_streams(). Each estimator appears once; all use the
  // same MethodWeights object (a stream with other weights, or a repeated one, fails with kUsage and
  // is not stepped). Never allocates, never throws.
  void step(std::span<Estimator* const> streams, std::span<const SensorFrame> frames,
            std::span<const FrameOptions> frame_options, std::span<Estimate> estimates,
            std::span<Status> statuses) noexcept;

  // Runs the steps deferred for these streams (same preconditions as step(); a stream that fails
  // them is left as it is).
  void flush(std::span<Estimator* const> streams) noexcept;

 private:
  // Whether streams[k] may take part (non-null, the weights of streams[0], not an earlier stream).
  Status check_stream(std::span<Estimator* const> streams, std::size_t k) const noexcept;
  // One nn::step_batch of network n over the gathered rows; scatters the outputs of the rows that
  // are this frame's calls (not the deferred ones).
  void run_rows(const MethodWeights& weights, Net n, std::size_t gathered, std::span<Estimator* const> streams) noexcept;
  // Runs, as one pass of network n (rnn4 or rnn6), the deferred vision-updater steps of the first
  // `count` streams that `take(k)` admits.
  template <class Take>
  void run_pending(const MethodWeights& weights, Net n, std::size_t count, std::span<Estimator* const> streams,
                   const Take& take) noexcept;

  int max_streams_;
  bool defer_vision_updater_;
  // Per network: the gathered inputs [max, input_size], outputs [max, output_size], the states and
  // which stream each row belongs to.
  struct NetRows {
    std::vector<float> input;
    std::vector<float> output;
    std::vector<nn::RecurrentState*> states;
    std::vector<int> stream;
    std::vector<char> deferred;  // the row is a deferred updater step (output discarded)
  };
  std::vector<NetRows> rows_;  // by Net index
  std::vector<char> active_;   // streams whose frame is in progress
};

}  // namespace robustcap::fusion
