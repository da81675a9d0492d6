#pragma once
// Estimator's per-stream state and the phases of one frame (spec §5.4), private to src/fusion:
// Estimator::step runs them for one stream, EstimatorBatch for many in lockstep.
//
// A frame's network calls come in kFrameRounds rounds. Within a round each network is stepped at
// most once per stream, and a round's inputs depend only on the outputs of the rounds before it, so
// a round's calls of one network can be made for every stream at once (nn::step_batch). Between
// rounds, end_round() reads the outputs, runs the per-stream arithmetic that follows them and writes
// the next round's inputs. The nets have separate states and no net reads another's state, so the
// order of the calls within a frame does not change any bit; the arithmetic between the calls is the
// same code whoever drives the rounds.
#include <array>
#include <optional>
#include <span>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/nn/method_constants.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::fusion::detail {

// Round 0: rnn4 (real landmarks), rnn2. Round 1: rnn3, rnn7, rnn8 and rnn6's first step. Round 2:
// rnn6's second step (the first frame of a sequence with c > conf_lo). Round 3: the vision updater's
// rnn6 and rnn4.
inline constexpr int kFrameRounds = 4;
// With defer_vision_updater, round 3's two steps are kept pending instead (their outputs feed no
// output of the frame, only the nets' states and the updater_visual_joints_camera record) and run
// before the stream's next steps of those nets: with round 0's rnn4 and round 1's rnn6 calls of the
// next frame when that frame does not step them itself there (it is not visual), else before round 0.

using Landmarks = std::array<std::array<float, 3>, body::kNumLandmarks>;
inline constexpr int kFloorSamples = 11;  // floor frozen after this many samples

// What every phase of one frame reads: the shared model, the options, the frame and the two
// quantities of step 1 (c and R). References only; lives from begin_frame to the last end_round.
struct FrameContext {
  const MethodWeights& weights;
  const body::BodyModel& body;
  const EstimatorOptions& options;
  const Vec3f& camera_gravity;
  const SensorFrame& frame;
  const FrameOptions& frame_options;
  double c;                   // mean landmark confidence (step 1)
  const Mat3f& R;             // camera_R_root = the pelvis IMU's bone (step 1)
  Mat3f Rt;                   // root_R_camera
};

struct EstimatorState {
  explicit EstimatorState(const MethodWeights& w) {
    nets.reserve(kNumNets);
    for (int i = 0; i < kNumNets; ++i) nets.emplace_back(w.net(static_cast<Net>(i)));
  }

  // Starts a frame: checks it (on failure nothing changes and no call is wanted), step 1, step 2
  // and round 0's inputs. `frame`, `frame_options` and `e` must stay alive until the last end_round.
  Status begin_frame(const MethodWeights& weights, const body::BodyModel& body, const EstimatorOptions& options,
                     const Vec3f& camera_gravity, const SensorFrame& frame, const FrameOptions& frame_options,
                     Estimate& e) noexcept;
  // Reads round `round`'s outputs and prepares the next round (after the last, finishes the frame;
  // a frame finished early, its updater deferred, ignores the rounds left).
  void end_round(int round) noexcept;
  // Whether the frame in progress steps rnn4 in round 0 and rnn6 in round 1 (c > conf_lo or first
  // frame), so that a pending step of those nets must run before round 0.
  bool visual_frame() const noexcept { return frame_visual; }
  // The pending steps one at a time (Estimator::step does this before a frame of its own).
  void run_pending(const MethodWeights& weights) noexcept;

  // The calls of the current round: wanted(n), with input call_input(n) and output call_output(n).
  bool wanted(Net n) const noexcept { return calls[index(n)]; }
  std::span<const float> call_input(Net n) const noexcept {
    return std::span<const float>(net_input[index(n)].data(), net_input_size(n));
  }
  std::span<float> call_output(Net n) noexcept { return std::span<float>(net_output[index(n)].data(), net_output_size(n)); }

  // The phases of one frame, in the order the rounds run them. Each reads the scratch the previous
  // ones left and writes its results into `e`; none allocates.
  void fill_imu_blocks(const FrameContext& f) noexcept;                          // step 2
  void read_inertial_and_visual_joints(const FrameContext& f, Estimate& e) noexcept;  // steps 3, 5
  void fuse_joints(const FrameContext& f, Estimate& e) noexcept;                 // step 6 (and which rnn6 steps)
  void read_pose(const FrameContext& f, Estimate& e) noexcept;                   // steps 4, 7, 8
  void read_visual_root(Estimate& e) noexcept;                                   // rnn6's p_c
  void feed_back_into_rnn2(const FrameContext& f, Estimate& e) noexcept;         // step 10
  Vec3f integrate_root(const FrameContext& f, Estimate& e) noexcept;             // steps 11, 12
  void correct_floor(const FrameContext& f, Estimate& e, Vec3f& t) noexcept;     // step 14
  void compute_synthetic_landmarks(const FrameContext& f, Estimate& e, const Vec3f& t) noexcept;  // step 17
  void prepare_vision_updater(Estimate& e) noexcept;                             // step 19's inputs
  void root_and_updater(const FrameContext& f, Estimate& e) noexcept;            // steps 8-19 between rounds 2 and 3
  void finish_frame(Estimate& e) noexcept;                                       // step 20

  void want(Net n) noexcept { calls[index(n)] = true; }
  // A call of the round that just ran: counted in net_steps.
  bool ran(Net n, Estimate& e) noexcept {
    if (!calls[index(n)]) return false;
    ++e.net_steps[index(n)];
    return true;
  }
  std::span<float> input_block(Net n, int offset, int size) noexcept {
    return std::span<float>(net_input[index(n)]).subspan(offset, size);
  }
  std::span<const float> output_of(Net n) const noexcept { return net_output[index(n)]; }

  // Sequence state (spec §5.2).
  std::vector<nn::RecurrentState> nets;  // by Net index
  bool has_last_foot_offsets = false;
  std::array<Vec3f, kNumFeet> last_foot_offsets = math::zero_vectors<kNumFeet>();
  bool has_last_tran = false;
  Vec3f last_tran = Vec3f::Zero();
  std::array<Vec3f, kFloorSamples> floor = math::zero_vectors<kFloorSamples>();
  int floor_len = 0;
  bool first_reach = true;
  // Live mode, kept across reset() like the original's class-level counter.
  int update_vision_count = 0;
  std::array<Vec3f, body::kNumLandmarks> cached_landmarks = math::zero_vectors<body::kNumLandmarks>();
  std::array<Vec3f, body::kNumJoints> cached_joints = math::zero_vectors<body::kNumJoints>();

  // The vision updater's steps kept for later (defer_vision_updater), by Net index (rnn4, rnn6 only).
  bool defer_vision_updater = false;
  std::array<bool, kNumNets> pending{};
  std::array<std::array<float, nn::method::kLargestInput>, kNumNets> pending_input{};
  std::array<float, nn::method::kLargestOutput> pending_output{};  // discarded

  // The frame in progress (begin_frame to the last end_round).
  std::optional<FrameContext> frame_context;
  bool frame_visual = false;
  Estimate* estimate = nullptr;
  std::array<bool, kNumNets> calls{};  // the nets of the current round
  int rnn6_steps_left = 0;             // rnn6 steps on the real data still to run this frame
  Vec3f root = Vec3f::Zero();          // t after step 18

  // Scratch, sized once: one input and one output buffer per network.
  std::array<std::array<float, nn::method::kLargestInput>, kNumNets> net_input{};
  std::array<std::array<float, nn::method::kLargestOutput>, kNumNets> net_output{};
  std::array<float, nn::method::kImuFloats> imu_root{};    // [a^r, o^r]
  std::array<float, nn::method::kImuFloats> imu_camera{};  // [a^c, o^c]
  std::array<float, nn::method::kJointFloats> init_input{};  // init_net's joints (step 10)
  std::array<Vec3f, kNumBodyJoints> visual_joints_root = math::zero_vectors<kNumBodyJoints>();
  std::array<Mat3f, body::kNumJoints> root_G = math::identity_matrices<body::kNumJoints>();  // rnn7 globals, root frame
  std::array<Mat3f, body::kNumJoints> global = math::identity_matrices<body::kNumJoints>();  // mesh FK globals, camera frame
  std::array<Vec3f, body::kNumJoints> bone_joints = math::zero_vectors<body::kNumJoints>();
  Landmarks synthetic{};
};

}  // namespace robustcap::fusion::detail
