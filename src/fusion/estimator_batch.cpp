#include "robustcap/fusion/estimator_batch.h"

#include <algorithm>
#include <string>

#include "estimator_state.h"
#include "robustcap/base/error.h"

namespace robustcap::fusion {

EstimatorBatch::EstimatorBatch(int max_streams) : max_streams_(max_streams) {
  if (max_streams < 1)
    throw Error(ErrorKind::kUsage, "estimator batch: max_streams is " + std::to_string(max_streams) + ", expected >= 1");
  const auto count = static_cast<std::size_t>(max_streams);
  rows_.resize(kNumNets);
  for (int i = 0; i < kNumNets; ++i) {
    const auto n = static_cast<Net>(i);
    rows_[i].input.resize(count * static_cast<std::size_t>(net_input_size(n)));
    rows_[i].output.resize(count * static_cast<std::size_t>(net_output_size(n)));
    rows_[i].states.resize(count);
    rows_[i].stream.resize(count);
  }
  active_.resize(count);
}

void EstimatorBatch::step(std::span<Estimator* const> streams, std::span<const SensorFrame> frames,
                          std::span<const FrameOptions> frame_options, std::span<Estimate> estimates,
                          std::span<Status> statuses) noexcept {
  const std::size_t count = streams.size();
  if (frames.size() != count || frame_options.size() != count || estimates.size() != count ||
      statuses.size() != count || count > static_cast<std::size_t>(max_streams_)) {
    for (Status& s : statuses)
      s = Status::failure(ErrorKind::kUsage, "estimator batch: expected spans of one count <= %d, got %zu streams, "
                          "%zu frames, %zu frame options, %zu estimates", max_streams_, count, frames.size(),
                          frame_options.size(), estimates.size());
    return;
  }
  if (count == 0) return;
  const MethodWeights* weights = streams[0] ? streams[0]->weights_ : nullptr;
  for (std::size_t k = 0; k < count; ++k) {
    active_[k] = 0;
    Estimator* e = streams[k];
    if (e == nullptr || e->weights_ != weights) {
      statuses[k] = Status::failure(ErrorKind::kUsage, "estimator batch: stream %zu is null or uses other weights than stream 0", k);
      continue;
    }
    if (std::find(streams.begin(), streams.begin() + static_cast<std::ptrdiff_t>(k), e) != streams.begin() + static_cast<std::ptrdiff_t>(k)) {
      statuses[k] = Status::failure(ErrorKind::kUsage, "estimator batch: stream %zu is an earlier stream again", k);
      continue;
    }
    statuses[k] = e->state_->begin_frame(*e->weights_, *e->body_, e->options_, e->camera_gravity_, frames[k],
                                         frame_options[k], estimates[k]);
    active_[k] = statuses[k].ok() ? 1 : 0;
  }

  for (int round = 0; round < detail::kFrameRounds; ++round) {
    for (int i = 0; i < kNumNets; ++i) {
      const auto n = static_cast<Net>(i);
      const auto in_size = static_cast<std::size_t>(net_input_size(n));
      const auto out_size = static_cast<std::size_t>(net_output_size(n));
      NetRows& r = rows_[i];
      std::size_t gathered = 0;
      for (std::size_t k = 0; k < count; ++k) {
        if (!active_[k]) continue;
        detail::EstimatorState& s = *streams[k]->state_;
        if (!s.wanted(n)) continue;
        const std::span<const float> in = s.call_input(n);
        std::copy(in.begin(), in.end(), r.input.begin() + static_cast<std::ptrdiff_t>(gathered * in_size));
        r.states[gathered] = &s.nets[i];
        r.stream[gathered] = static_cast<int>(k);
        ++gathered;
      }
      if (gathered == 0) continue;
      nn::step_batch(weights->net(n), std::span<nn::RecurrentState* const>(r.states.data(), gathered),
                     std::span<const float>(r.input.data(), gathered * in_size),
                     std::span<float>(r.output.data(), gathered * out_size));
      for (std::size_t g = 0; g < gathered; ++g) {
        const std::span<float> out = streams[static_cast<std::size_t>(r.stream[g])]->state_->call_output(n);
        std::copy_n(r.output.begin() + static_cast<std::ptrdiff_t>(g * out_size), out_size, out.begin());
      }
    }
    for (std::size_t k = 0; k < count; ++k)
      if (active_[k]) streams[k]->state_->end_round(round);
  }
}

}  // namespace robustcap::fusion
