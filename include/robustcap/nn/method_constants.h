#pragma once
// The method's fixed sizes and scale factors in one table: the networks' input layouts and output
// widths (spec §3.3-3.4), init_net's input (spec §3.2), rnn3's velocity scale and the frame rate
// (spec §4.4). The runtime (nn, fusion) and the trainer (train) read them from here, so a layout
// is written once. Only the hidden widths are free: they come from the weights' shapes.
//
// Header-only (with base/method_rates.h) so every layer from nn up can use it; the counts are repeated
// here rather than taken from body/ (which nn does not link), and fusion checks them against
// body::kNumImus, body::kNumJoints and body::kNumLandmarks.
#include "robustcap/base/method_rates.h"

namespace robustcap::nn::method {

// Counts behind the layouts.
inline constexpr int kImus = 6;                      // IMU order of docs/architecture.md, root IMU last
inline constexpr int kPoseJoints = 24;               // SMPL joints 0..23
inline constexpr int kPredictedJoints = kPoseJoints - 1;  // joints 1..23, root-relative, what the joint nets predict
inline constexpr int kLandmarks = 33;                // MediaPipe Pose landmarks

// Blocks of the input vectors, in floats (spec §3.4): every input starts with [a, o].
inline constexpr int kAccFloats = kImus * 3;                     // 18: accelerations, [6,3]
inline constexpr int kOriFloats = kImus * 9;                     // 54: orientations, [6,3,3] row-major
inline constexpr int kImuFloats = kAccFloats + kOriFloats;       // 72: [a, o]
inline constexpr int kJointFloats = kPredictedJoints * 3;        // 69: joints 1..23 x (x, y, z)
inline constexpr int kLandmarkFloats = kLandmarks * 3;           // 99: 33 x (x, y, confidence)
inline constexpr int kGlobal6dFloats = kPoseJoints * 6;          // 144: 24 x 6D global rotations

// Input widths: [a, o] then the net's own block(s).
inline constexpr int kRnn2Input = kImuFloats;                                   // 72
inline constexpr int kRnn3Input = kImuFloats + kJointFloats;                    // 141: + rnn2's joints
inline constexpr int kRnn4Input = kImuFloats + kLandmarkFloats;                 // 171: + normalised landmarks
inline constexpr int kRnn6Input = kImuFloats + kLandmarkFloats + kJointFloats;  // 240: + raw landmarks, rnn4's joints
inline constexpr int kRnn7Input = kImuFloats + kJointFloats;                    // 141: + fused joints
inline constexpr int kRnn8Input = kImuFloats + kJointFloats;                    // 141: as rnn7
inline constexpr int kLargestInput = kRnn6Input;

// Output widths.
inline constexpr int kRnn2Output = kJointFloats;     // 69: joints, root frame
inline constexpr int kRnn3Output = 3;                // root velocity / kVelocityScale, root frame
inline constexpr int kRnn4Output = kJointFloats;     // 69: joints, camera frame
inline constexpr int kRnn6Output = 3;                // root position, camera frame
inline constexpr int kRnn7Output = kGlobal6dFloats;  // 144
inline constexpr int kRnn8Output = 2;                // contact logits, left and right foot
inline constexpr int kLargestOutput = kRnn7Output;

// rnn2's init_net maps the fused joints to the LSTM state (spec §3.2).
inline constexpr int kInitNetInput = kJointFloats;  // 69

// rnn3's velocity scale (its output is the root velocity in m/s divided by it) and the frame rate of
// the IMUs, the networks and the training data; defined in base/ so that synth's shards share them.
using robustcap::method::kNetworkFps;
using robustcap::method::kVelocityScale;

}  // namespace robustcap::nn::method
