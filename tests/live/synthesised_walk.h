#pragma once
// The synthesised walk the live tests send through their packet paths and sensor links: a
// procedural walk of the built-in body through six virtual IMUs and the keypoints of a random
// camera, all drawn from `seed` (the same seed gives the same sequence).
#include <cstdint>
#include <random>

#include "robustcap/body/body_model.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/procedural_motion.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::live::testing {

inline const body::BodyModel& default_body_model() {
  static const body::BodyModel b = body::BodyModel::default_body();
  return b;
}

inline synth::SensorSequence synthesised_walk(int frames, std::uint64_t seed) {
  synth::WalkOptions w;
  w.frames = frames;
  const motion::Motion m = synth::make_walking_motion(w);
  std::mt19937_64 rng(seed);
  synth::PosedSequence posed;
  synth::pose_sequence(default_body_model(), m, posed);
  const synth::Camera cam = synth::random_camera(synth::RandomCameraOptions{}, posed.joints, posed.joints[0], rng);
  synth::SensorSequence s;
  synth::synthesize_sensors(default_body_model(), m, cam, {}, nullptr, synth::SensorSynthesisOptions{}, rng, s);
  return s;
}

}  // namespace robustcap::live::testing
