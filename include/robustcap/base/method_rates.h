#pragma once
// The two scalars of the method that the training data, the trained weights and the runtime must
// share (spec §4.4): the frame rate and rnn3's velocity scale. Defined here, in the lowest layer,
// because synth (the training shards) and nn/fusion/train (the networks) all need them and neither
// side may include the other; nn/method_constants.h re-exports them beside the input layouts.
// The weight files record them in their metadata and the loader checks them (fusion/method_weights.h).
namespace robustcap::method {

// rnn3 predicts the root velocity in m/s divided by this (TransPose's vel_scale); its training
// labels are divided by the same.
inline constexpr float kVelocityScale = 3.0f;
// Frames per second of the IMUs, the networks and the training data.
inline constexpr double kNetworkFps = 60.0;

}  // namespace robustcap::method
