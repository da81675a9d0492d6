// fusion::EstimatorBatch and the batched runner (run_sequences) against the one-stream path: a
// lockstep batch of streams of different lengths, first-frame flags and confidence regimes gives
// every stream exactly the bits Estimator::step gives it alone (every output and intermediate, the
// branches and network step counts), with the vision updater run in place or deferred to the next
// step, and the stream goes on alone or after flush() with the same bits; a rejected frame fails its
// stream only, the batch step allocates nothing, and the runner's results equal run_sequence's on 1
// and 2 threads and any batch.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <mutex>
#include <string>
#include <vector>

#include "fusion/reference_support.h"
#include "robustcap/base/error.h"
#include "robustcap/fusion/batch_runner.h"
#include "robustcap/fusion/estimator_batch.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/nn/precision.h"
#include "support/alloc_counter.h"

namespace robustcap::fusion {
namespace {

template <typename T>
bool same_bits(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

template <typename T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

// Everything step() writes, compared bit for bit (field by field: Estimate has padding).
// `updater_record`: also updater_visual_joints_camera (not written when the updater is deferred).
void expect_same_estimate(const Estimate& a, const Estimate& b, const std::string& where, bool updater_record = true) {
  EXPECT_TRUE(same_bits(a.local_rotations, b.local_rotations)) << where;
  EXPECT_TRUE(same_bits(a.p_camera_root, b.p_camera_root)) << where;
  EXPECT_TRUE(same_bits(a.confidence, b.confidence)) << where;
  EXPECT_TRUE(same_bits(a.contact, b.contact)) << where;
  EXPECT_TRUE(same_bits(a.branches, b.branches)) << where;
  EXPECT_TRUE(same_bits(a.inertial_joints_root, b.inertial_joints_root)) << where;
  EXPECT_TRUE(same_bits(a.root_velocity_div3_root, b.root_velocity_div3_root)) << where;
  EXPECT_EQ(a.has_visual_root, b.has_visual_root) << where;
  if (a.branches.visual) {
    EXPECT_TRUE(same_bits(a.visual_joints_camera, b.visual_joints_camera)) << where;
  }
  if (a.has_visual_root) {
    EXPECT_TRUE(same_bits(a.visual_root_camera, b.visual_root_camera)) << where;
  }
  EXPECT_TRUE(same_bits(a.visual_weight, b.visual_weight)) << where;
  EXPECT_TRUE(same_bits(a.fused_joints_root, b.fused_joints_root)) << where;
  EXPECT_TRUE(same_bits(a.global_6d_root, b.global_6d_root)) << where;
  EXPECT_TRUE(same_bits(a.foot_offsets_camera, b.foot_offsets_camera)) << where;
  EXPECT_TRUE(same_bits(a.root_after_displacement, b.root_after_displacement)) << where;
  EXPECT_TRUE(same_bits(a.root_after_blend, b.root_after_blend)) << where;
  EXPECT_TRUE(same_bits(a.root_after_floor, b.root_after_floor)) << where;
  EXPECT_TRUE(same_bits(a.root_after_override, b.root_after_override)) << where;
  EXPECT_TRUE(same_bits(a.root_after_reprojection, b.root_after_reprojection)) << where;
  EXPECT_TRUE(same_bits(a.synthetic_landmarks_camera, b.synthetic_landmarks_camera)) << where;
  EXPECT_TRUE(same_bits(a.synthetic_joints_camera, b.synthetic_joints_camera)) << where;
  if (a.branches.vision_updater && updater_record) {
    EXPECT_TRUE(same_bits(a.updater_visual_joints_camera, b.updater_visual_joints_camera)) << where;
  }
  EXPECT_EQ(a.floor_samples, b.floor_samples) << where;
  EXPECT_EQ(a.net_steps, b.net_steps) << where;
}

void expect_same_result(const SequenceResult& a, const SequenceResult& b, const std::string& where) {
  EXPECT_EQ(a.frames, b.frames) << where;
  EXPECT_TRUE(same_bits(a.pose, b.pose)) << where;
  EXPECT_TRUE(same_bits(a.p_camera_root, b.p_camera_root)) << where;
  EXPECT_TRUE(same_bits(a.confidence, b.confidence)) << where;
  EXPECT_TRUE(same_bits(a.contact, b.contact)) << where;
  EXPECT_EQ(a.regime, b.regime) << where;
}

// The reference sequences (real trained weights' inputs: high, lerp and low confidence, long
// occlusions, a first frame occluded, a known first root) and variants of them: cut to other
// lengths, first_frame toggled, confidences scaled into the lerp band or zeroed over a stretch,
// a moving camera (per-frame gravity).
std::vector<SensorRecording> recordings() {
  std::vector<SensorRecording> out;
  for (const auto& name : testing::reference_sequences()) {
    const testing::ReferenceSequence seq(name);
    SensorRecording r;
    r.source = name;
    r.frames = seq.frames;
    r.imu_ori = seq.oric;
    r.imu_acc = seq.accc;
    r.kp2d = seq.j2dc;
    r.gravity = seq.gravity;
    r.first_frame = seq.first_frame[0] != 0;
    if (seq.has_first_tran[0] != 0) r.first_tran = Vec3f(seq.first_tran[0], seq.first_tran[1], seq.first_tran[2]);
    out.push_back(r);
  }
  const std::size_t base = out.size();
  auto cut = [](SensorRecording r, int frames, const std::string& tag) {
    r.source += tag;
    r.frames = frames;
    r.imu_ori.resize(static_cast<std::size_t>(frames) * 54);
    r.imu_acc.resize(static_cast<std::size_t>(frames) * 18);
    r.kp2d.resize(static_cast<std::size_t>(frames) * 99);
    return r;
  };
  for (std::size_t i = 0; i < base; ++i) {
    out.push_back(cut(out[i], 1 + static_cast<int>(17 * i), " cut"));
    SensorRecording toggled = cut(out[i], out[i].frames - 40 + static_cast<int>(i), " first_frame toggled");
    toggled.first_frame = !toggled.first_frame;
    toggled.first_tran.reset();
    out.push_back(toggled);
  }
  SensorRecording lerp = out[0];
  lerp.source += " lerp band";
  for (std::size_t k = 2; k < lerp.kp2d.size(); k += 3) lerp.kp2d[k] *= 0.86f;
  out.push_back(lerp);
  SensorRecording dropout = out[1];
  dropout.source += " dropout, first frame occluded";
  dropout.first_frame = true;
  dropout.first_tran.reset();
  for (int t = 0; t < dropout.frames; ++t)
    if (t < 3 || (t / 25) % 3 == 1)
      for (int n = 0; n < 33; ++n) dropout.kp2d[(static_cast<std::size_t>(t) * 33 + n) * 3 + 2] = 0.0f;
  out.push_back(dropout);
  SensorRecording moving = out[2];
  moving.source += " per-frame gravity";
  for (int t = 0; t < moving.frames; ++t)
    moving.gravity_per_frame.push_back(
        (math::axis_angle_to_matrix<float>(Vec3f(0.002f * t, 0.0f, 0.001f * t)) * *moving.gravity).normalized());
  out.push_back(moving);
  return out;
}

BatchRunOptions run_options(int threads, int batch) {
  BatchRunOptions o;
  o.threads = threads;
  o.batch = batch;
  return o;
}

class EstimatorBatchTest : public ::testing::Test {
 protected:
  MethodWeights weights = MethodWeights::load(testing::reference_dir() / "weights.pt");
  body::BodyModel body = body::BodyModel::load_smpl_npz(testing::reference_body_path());
  std::vector<SensorRecording> recs = recordings();
};

SensorFrame frame_of(const SensorRecording& r, int t) {
  SensorFrame f;
  for (int n = 0; n < 33; ++n)
    for (int d = 0; d < 3; ++d) f.kp2d[n][d] = r.kp2d[(static_cast<std::size_t>(t) * 33 + n) * 3 + d];
  for (int i = 0; i < 6; ++i) {
    for (int d = 0; d < 3; ++d) f.acc_camera[i][d] = r.imu_acc[(static_cast<std::size_t>(t) * 6 + i) * 3 + d];
    for (int k = 0; k < 9; ++k) f.camera_R_bone[i](k / 3, k % 3) = r.imu_ori[(static_cast<std::size_t>(t) * 6 + i) * 9 + k];
  }
  return f;
}

// Steps every recording in one lockstep batch (streams leave as they end) and, beside it, each
// alone; frame 5 of stream 3 is rejected (a confidence out of range) in both.
void run_lockstep_against_alone(const MethodWeights& weights, const body::BodyModel& body,
                                const std::vector<SensorRecording>& recs, const EstimatorOptions& options,
                                int max_streams, bool defer, const std::string& tag) {
  const std::size_t n = recs.size();
  std::vector<Estimator> batched, alone;
  for (std::size_t k = 0; k < n; ++k) {
    batched.emplace_back(weights, body, options);
    alone.emplace_back(weights, body, options);
    if (recs[k].gravity) {
      batched[k].set_gravity(*recs[k].gravity);
      alone[k].set_gravity(*recs[k].gravity);
    }
  }
  EstimatorBatch batch(max_streams, defer);
  std::vector<Estimator*> streams;
  std::vector<SensorFrame> frames;
  std::vector<FrameOptions> frame_options;
  std::vector<Estimate> estimates(n);
  std::vector<Status> statuses(n);
  std::vector<std::size_t> which;
  std::array<int, kNumConfidenceRegimes> regimes{};
  int first_frames_low = 0, double_rnn6 = 0, updater = 0, feedback = 0, rejected = 0;
  long allocations = 0;
  // Each stream's next frame: at most max_streams step together, the first ones not yet ended.
  std::vector<int> next(n, 0);
  for (;;) {
    streams.clear();
    frames.clear();
    frame_options.clear();
    which.clear();
    for (std::size_t k = 0; k < n && streams.size() < static_cast<std::size_t>(max_streams); ++k) {
      const int t = next[k];
      if (t >= recs[k].frames) continue;
      SensorFrame f = frame_of(recs[k], t);
      if (k == 3 && t == 5) f.kp2d[7][2] = 1.5f;
      if (!recs[k].gravity_per_frame.empty()) {
        batched[k].set_gravity(recs[k].gravity_per_frame[static_cast<std::size_t>(t)]);
        alone[k].set_gravity(recs[k].gravity_per_frame[static_cast<std::size_t>(t)]);
      }
      FrameOptions fo;
      fo.first_frame = t == 0 && recs[k].first_frame;
      if (t == 0) fo.first_tran = recs[k].first_tran;
      streams.push_back(&batched[k]);
      frames.push_back(f);
      frame_options.push_back(fo);
      which.push_back(k);
    }
    if (streams.empty()) break;
    const std::size_t m = streams.size();
    {
      const test::AllocationCounter counter;
      batch.step(streams, frames, frame_options, std::span(estimates.data(), m), std::span(statuses.data(), m));
      allocations += counter.allocations();
    }
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t k = which[j];
      const int t = next[k]++;
      Estimate e;
      const Status s = alone[k].step(frames[j], frame_options[j], e);
      const std::string where = tag + " " + recs[k].source + " frame " + std::to_string(t);
      ASSERT_EQ(statuses[j].ok(), s.ok()) << where;
      if (!s.ok()) {
        EXPECT_EQ(statuses[j].message(), s.message()) << where;
        ++rejected;
        continue;
      }
      expect_same_estimate(estimates[j], e, where, !defer);
      ++regimes[e.branches.high ? 2 : e.branches.lerp ? 1 : 0];
      first_frames_low += frame_options[j].first_frame && e.branches.low;
      double_rnn6 += e.net_steps[index(Net::kRnn6)] == 2;
      updater += e.branches.vision_updater;
      feedback += e.branches.feedback;
    }
  }
  EXPECT_EQ(allocations, 0) << tag;
  EXPECT_EQ(rejected, 1) << tag;
  // Past the last frame (steps may still be pending): one more frame alone, then one in a batch
  // after flush(), still give the bits of the estimator that never was in a batch.
  for (std::size_t k = 0; k < n; ++k) {
    const SensorFrame f = frame_of(recs[k], 0);
    Estimate a, b;
    ASSERT_TRUE(batched[k].step(f, FrameOptions{}, a).ok());
    ASSERT_TRUE(alone[k].step(f, FrameOptions{}, b).ok());
    expect_same_estimate(a, b, tag + " " + recs[k].source + " alone after the batch");
  }
  std::vector<Estimator*> all;
  for (auto& e : batched) all.push_back(&e);
  all.resize(std::min<std::size_t>(all.size(), static_cast<std::size_t>(max_streams)));
  std::vector<SensorFrame> again;
  for (std::size_t k = 0; k < all.size(); ++k) again.push_back(frame_of(recs[k], 1 % recs[k].frames));
  std::vector<FrameOptions> none(all.size());
  batch.step(all, again, none, std::span(estimates.data(), all.size()), std::span(statuses.data(), all.size()));
  for (std::size_t k = 0; k < all.size(); ++k) ASSERT_TRUE(statuses[k].ok()) << statuses[k].message();
  batch.flush(all);
  for (std::size_t k = 0; k < all.size(); ++k) {
    const SensorFrame f = frame_of(recs[k], 2 % recs[k].frames);
    Estimate a, b, c;
    ASSERT_TRUE(alone[k].step(again[k], FrameOptions{}, c).ok());
    ASSERT_TRUE(batched[k].step(f, FrameOptions{}, a).ok());
    ASSERT_TRUE(alone[k].step(f, FrameOptions{}, b).ok());
    expect_same_estimate(a, b, tag + " " + recs[k].source + " after flush");
  }
  // The inputs reached every case the batch must gather differently.
  EXPECT_GT(regimes[0], 0) << tag;
  EXPECT_GT(regimes[1], 0) << tag;
  EXPECT_GT(regimes[2], 0) << tag;
  EXPECT_GT(first_frames_low, 0) << tag;
  EXPECT_GT(double_rnn6, 0) << tag;
  EXPECT_GT(updater, 0) << tag;
  EXPECT_GT(feedback, 0) << tag;
}

TEST_F(EstimatorBatchTest, LockstepStreamsGetTheBitsOfEachAlone) {
  ASSERT_GE(recs.size(), 10u);
  EstimatorOptions reproj;
  reproj.use_reprojection = true;
  for (const bool defer : {false, true}) {
    const std::string tag = defer ? "deferred updater, " : "";
    run_lockstep_against_alone(weights, body, recs, EstimatorOptions{}, static_cast<int>(recs.size()), defer,
                               tag + "paper options");
    run_lockstep_against_alone(weights, body, recs, reproj, 5, defer, tag + "reprojection, 5 at a time");
    run_lockstep_against_alone(weights, body, recs, EstimatorOptions::live_values(), 3, defer, tag + "live, 3 at a time");
  }
  // More streams than one nn::step_batch pass takes (kMaxStepBatch): the nets run in passes.
  std::vector<SensorRecording> many = recs;
  while (many.size() <= static_cast<std::size_t>(nn::kMaxStepBatch)) {
    for (const SensorRecording& r : recs) many.push_back(r);
  }
  ASSERT_GT(many.size(), static_cast<std::size_t>(nn::kMaxStepBatch));
  run_lockstep_against_alone(weights, body, many, EstimatorOptions{}, static_cast<int>(many.size()), true,
                             "deferred updater, " + std::to_string(many.size()) + " streams");
}

TEST_F(EstimatorBatchTest, MismatchedSpansAndRepeatedStreamsAreRefused) {
  Estimator a(weights, body);
  EstimatorBatch batch(2);
  std::vector<Estimator*> twice = {&a, &a};
  std::vector<SensorFrame> frames(2);
  std::vector<FrameOptions> fo(2);
  std::vector<Estimate> estimates(2);
  std::vector<Status> statuses(2);
  batch.step(twice, frames, fo, estimates, statuses);
  EXPECT_TRUE(statuses[0].ok());
  ASSERT_FALSE(statuses[1].ok());
  EXPECT_EQ(statuses[1].kind(), ErrorKind::kUsage);
  const MethodWeights other = MethodWeights::load(testing::reference_dir() / "weights.pt");
  Estimator b(other, body);
  std::vector<Estimator*> mixed = {&a, &b};
  batch.step(mixed, frames, fo, estimates, statuses);
  EXPECT_FALSE(statuses[1].ok());
  EXPECT_NE(std::string(statuses[1].message()).find("other weights"), std::string::npos);
  std::vector<Estimator*> three = {&a, &b, &a};
  std::vector<Status> three_statuses(3);
  std::vector<SensorFrame> three_frames(3);
  std::vector<FrameOptions> three_fo(3);
  std::vector<Estimate> three_estimates(3);
  batch.step(three, three_frames, three_fo, three_estimates, three_statuses);
  for (const Status& s : three_statuses) EXPECT_FALSE(s.ok());
  EXPECT_THROW(EstimatorBatch(0), Error);
}

TEST_F(EstimatorBatchTest, RunnerEqualsRunSequenceOnAnyThreadsAndBatch) {
  std::vector<SequenceResult> alone(recs.size());
  for (std::size_t k = 0; k < recs.size(); ++k) {
    Estimator e(weights, body);
    run_sequence(e, recs[k], alone[k]);
  }
  for (const int threads : {1, 2}) {
    for (const int batch : {1, 3, 16}) {
      const std::vector<SequenceResult> results = run_sequences(weights, body, EstimatorOptions{}, recs, run_options(threads, batch));
      ASSERT_EQ(results.size(), recs.size());
      for (std::size_t k = 0; k < recs.size(); ++k)
        expect_same_result(results[k], alone[k],
                           recs[k].source + " threads " + std::to_string(threads) + " batch " + std::to_string(batch));
    }
  }
}

TEST_F(EstimatorBatchTest, RunnerEqualsRunSequenceAtEveryPrecision) {
  // The bf16 and int8 nets' step_batch gives the bits of their step(), so batches equal streams alone there too.
  for (const nn::Precision precision : {nn::Precision::kBf16, nn::Precision::kInt8}) {
    const MethodWeights converted = weights.with_precision(precision);
    const std::vector<SequenceResult> results = run_sequences(converted, body, EstimatorOptions{}, recs, run_options(2, 5));
    for (std::size_t k = 0; k < recs.size(); ++k) {
      Estimator e(converted, body);
      SequenceResult alone;
      run_sequence(e, recs[k], alone);
      expect_same_result(results[k], alone, recs[k].source + " " + std::string(nn::to_string(precision)));
    }
  }
}

TEST_F(EstimatorBatchTest, ABadSequenceFailsAloneAndIsNamed) {
  std::vector<SensorRecording> some(recs.begin(), recs.begin() + 6);
  some[2].kp2d[(7 * 33 + 4) * 3 + 2] = -0.5f;  // frame 7, landmark 4: a confidence below 0
  some[4].imu_acc.resize(10);                   // arrays that do not hold its frames
  std::string alone_message;
  try {
    Estimator e(weights, body);
    SequenceResult r;
    run_sequence(e, some[2], r);
  } catch (const Error& e) {
    alone_message = e.what();
  }
  ASSERT_NE(alone_message.find("frame 7"), std::string::npos) << alone_message;
  // In memory: the lowest failing index is thrown, as run_sequence throws it.
  try {
    (void)run_sequences(weights, body, EstimatorOptions{}, some, run_options(2, 4));
    ADD_FAILURE() << "expected a failure";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), alone_message);
  }
  // With callbacks: the others are delivered, each failure reported once with its index.
  std::vector<int> done, failed;
  std::vector<std::string> messages;
  std::mutex done_mutex;
  BatchSequences sequences;
  sequences.count = static_cast<int>(some.size());
  sequences.load = [&](int i) {
    if (i == 5) throw Error(ErrorKind::kIo, "sequence 5: no such file");
    return some[static_cast<std::size_t>(i)];
  };
  sequences.done = [&](int i, SequenceResult& r) {
    Estimator e(weights, body);
    SequenceResult want;
    run_sequence(e, some[static_cast<std::size_t>(i)], want);
    expect_same_result(r, want, "sequence " + std::to_string(i));
    const std::lock_guard lock(done_mutex);
    done.push_back(i);
  };
  sequences.failed = [&](const SequenceFailure& f) {
    failed.push_back(f.index);
    messages.push_back(f.message);
  };
  int last_finished = -1;
  BatchRunOptions options = run_options(2, 2);
  options.progress = [&](const BatchProgress& p) {
    EXPECT_GE(p.finished, last_finished);
    EXPECT_LE(p.fraction, 1.0);
    last_finished = p.finished;
  };
  EXPECT_EQ(run_sequences(weights, body, EstimatorOptions{}, sequences, options), 3);
  std::sort(done.begin(), done.end());
  EXPECT_EQ(done, (std::vector<int>{0, 1, 3}));
  ASSERT_EQ(failed.size(), 3u);
  for (std::size_t k = 0; k < failed.size(); ++k) {
    if (failed[k] == 2) {
      EXPECT_EQ(messages[k], alone_message);
    } else if (failed[k] == 4) {
      EXPECT_NE(messages[k].find("expected arrays of"), std::string::npos) << messages[k];
    } else {
      EXPECT_EQ(failed[k], 5);
      EXPECT_EQ(messages[k], "sequence 5: no such file");
    }
  }
  EXPECT_EQ(last_finished, 6);
}

}  // namespace
}  // namespace robustcap::fusion
