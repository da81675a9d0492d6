#pragma once
// The frame loop's pieces that run_sequence and the batched runner share, so both read a recording,
// start the estimator and collect the results the same way. Private to src/fusion.
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/sequence_runner.h"

namespace robustcap::fusion::detail {

// Throws robustcap::Error(kShape) naming the source when the arrays or gravity_per_frame do not hold
// `frames` frames.
void check_recording_arrays(const SensorRecording& recording);
// Frame t of the recording's flat arrays (sizes checked by check_recording_arrays).
void load_frame(const SensorRecording& recording, int t, SensorFrame& frame) noexcept;
// Resets the estimator and sets the recording's gravity when it has one (per-frame gravity is set
// by frame_setup before each step).
void start_sequence(Estimator& estimator, const SensorRecording& recording) noexcept;
// Frame t's options (first_frame and first_tran on frame 0) and, with gravity_per_frame, its gravity.
void frame_setup(Estimator& estimator, const SensorRecording& recording, int t, FrameOptions& frame_options) noexcept;
// Sizes `out` for the recording's frames.
void start_result(const SensorRecording& recording, SequenceResult& out);
// Frame t's outputs into `out`.
void store_frame(const Estimate& estimate, int t, SequenceResult& out) noexcept;
// "<source>: frame <t>: <message>", the message of a rejected frame.
std::string frame_error(const SensorRecording& recording, int t, const Status& status);

}  // namespace robustcap::fusion::detail
