#include "robustcap/fusion/estimator_batch.h"

#include <algorithm>
#include <string>

#include "estimator_state.h"
#include "robustcap/base/error.h"

namespace robustcap::fusion {

EstimatorBatch::EstimatorBatch(int max_streams, bool defer_vision_updater)
    : max_streams_(max_streams), defer_vision_updater_(defer_vision_updater) {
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
    rows_[i].deferred.resize(count);
  }
  active_.resize(count);
}

Status EstimatorBatch::check_stream(std::span<Estimator* const> streams, std::size_t k) const noexcept {
  const Estimator* e = streams[k];
  if (e == nullptr || streams[0] == nullptr || e->weights_ != streams[0]->weights_)
    return Status::failure(ErrorKind::kUsage, "estimator batch: stream %zu is null or uses other weights than stream 0", k);
  const auto end = streams.begin() + static_cast<std::ptrdiff_t>(k);
  if (std::find(streams.begin(), end, e) != end)
    return Status::failure(ErrorKind::kUsage, "estimator batch: stream %zu is an earlier stream again", k);
  return {};
}

void EstimatorBatch::run_rows(const MethodWeights& weights, Net n, std::size_t gathered,
                              std::span<Estimator* const> streams) noexcept {
  if (gathered == 0) return;
  NetRows& r = rows_[index(n)];
  const auto in_size = static_cast<std::size_t>(net_input_size(n));
  const auto out_size = static_cast<std::size_t>(net_output_size(n));
  nn::step_batch(weights.net(n), std::span<nn::RecurrentState* const>(r.states.data(), gathered),
                 std::span<const float>(r.input.data(), gathered * in_size),
                 std::span<float>(r.output.data(), gathered * out_size));
  for (std::size_t g = 0; g < gathered; ++g) {
    if (r.deferred[g]) continue;
    const std::span<float> out = streams[static_cast<std::size_t>(r.stream[g])]->state_->call_output(n);
    std::copy_n(r.output.begin() + static_cast<std::ptrdiff_t>(g * out_size), out_size, out.begin());
  }
}

template <class Take>
void EstimatorBatch::run_pending(const MethodWeights& weights, Net n, std::size_t count,
                                 std::span<Estimator* const> streams, const Take& take) noexcept {
  const int i = index(n);
  const auto in_size = static_cast<std::size_t>(net_input_size(n));
  NetRows& r = rows_[i];
  std::size_t gathered = 0;
  for (std::size_t k = 0; k < count; ++k) {
    if (!take(k)) continue;
    detail::EstimatorState& s = *streams[k]->state_;
    if (!s.pending[i]) continue;
    std::copy_n(s.pending_input[i].begin(), in_size, r.input.begin() + static_cast<std::ptrdiff_t>(gathered * in_size));
    s.pending[i] = false;
    r.states[gathered] = &s.nets[i];
    r.stream[gathered] = static_cast<int>(k);
    r.deferred[gathered] = 1;
    ++gathered;
  }
  run_rows(weights, n, gathered, streams);
}

void EstimatorBatch::flush(std::span<Estimator* const> streams) noexcept {
  const std::size_t count = std::min(streams.size(), static_cast<std::size_t>(max_streams_));
  if (count == 0 || streams[0] == nullptr) return;
  for (const Net n : {Net::kRnn6, Net::kRnn4})
    run_pending(*streams[0]->weights_, n, count, streams, [&](std::size_t k) { return check_stream(streams, k).ok(); });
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
  for (std::size_t k = 0; k < count; ++k) {
    active_[k] = 0;
    statuses[k] = check_stream(streams, k);
    if (!statuses[k].ok()) continue;
    Estimator& e = *streams[k];
    e.state_->defer_vision_updater = defer_vision_updater_;
    statuses[k] = e.state_->begin_frame(*e.weights_, *e.body_, e.options_, e.camera_gravity_, frames[k],
                                        frame_options[k], estimates[k]);
    active_[k] = statuses[k].ok() ? 1 : 0;
    if (!active_[k]) e.state_->defer_vision_updater = false;
  }
  const MethodWeights& weights = *streams[0]->weights_;

  // Before round 0: deferred steps of streams whose frame steps the same nets first thing.
  for (const Net n : {Net::kRnn6, Net::kRnn4})
    run_pending(weights, n, count, streams, [&](std::size_t k) { return active_[k] && streams[k]->state_->visual_frame(); });

  for (int round = 0; round < detail::kFrameRounds; ++round) {
    for (int i = 0; i < kNumNets; ++i) {
      const auto n = static_cast<Net>(i);
      const auto in_size = static_cast<std::size_t>(net_input_size(n));
      // The deferred steps of the other streams join the frame's first call of their net.
      const bool take_deferred = (round == 0 && n == Net::kRnn4) || (round == 1 && n == Net::kRnn6);
      NetRows& r = rows_[i];
      std::size_t gathered = 0;
      for (std::size_t k = 0; k < count; ++k) {
        if (!active_[k]) continue;
        detail::EstimatorState& s = *streams[k]->state_;
        const bool deferred = take_deferred && s.pending[i];
        if (!deferred && !s.wanted(n)) continue;
        const float* in = deferred ? s.pending_input[i].data() : s.call_input(n).data();
        std::copy_n(in, in_size, r.input.begin() + static_cast<std::ptrdiff_t>(gathered * in_size));
        if (deferred) s.pending[i] = false;
        r.states[gathered] = &s.nets[i];
        r.stream[gathered] = static_cast<int>(k);
        r.deferred[gathered] = deferred ? 1 : 0;
        ++gathered;
      }
      run_rows(weights, n, gathered, streams);
    }
    for (std::size_t k = 0; k < count; ++k)
      if (active_[k]) streams[k]->state_->end_round(round);
  }
  for (std::size_t k = 0; k < count; ++k)
    if (active_[k]) streams[k]->state_->defer_vision_updater = false;
}

}  // namespace robustcap::fusion
