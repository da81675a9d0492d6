#include "robustcap/synth/procedural_motion.h"

#include <cmath>
#include <numbers>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::synth {
namespace {

using body::index;
using body::Joint;

void require(bool ok, const char* field, const std::string& expected, double got) {
  if (!ok) {
    throw Error(ErrorKind::kValue,
                std::string("WalkOptions.") + field + ": expected " + expected + ", got " + std::to_string(got));
  }
}

float deg(float d) { return d * std::numbers::pi_v<float> / 180.0f; }

}  // namespace

void WalkOptions::validate() const {
  require(frames >= 1, "frames", ">= 1", frames);
  require(std::isfinite(fps) && fps > 0, "fps", "> 0", fps);
  require(std::isfinite(speed_mps) && speed_mps >= 0, "speed_mps", ">= 0", speed_mps);
  require(std::isfinite(stride_hz) && stride_hz > 0, "stride_hz", "> 0", stride_hz);
  require(std::isfinite(turn_deg_per_s), "turn_deg_per_s", "a finite number", turn_deg_per_s);
  require(std::isfinite(root_height_m) && root_height_m > 0, "root_height_m", "> 0", root_height_m);
  for (float v : {hip_swing_deg, knee_bend_deg, arm_swing_deg, arm_down_deg, elbow_bend_deg, bob_m}) {
    require(std::isfinite(v) && std::abs(v) <= 180.0f, "angle or bob", "a finite value within +-180", v);
  }
}

motion::Motion make_walking_motion(const WalkOptions& options) {
  options.validate();
  motion::Motion m;
  m.fps = options.fps;
  m.source = "procedural walk";
  m.resize(options.frames);
  const float two_pi = 2.0f * std::numbers::pi_v<float>;
  const float omega = deg(options.turn_deg_per_s);
  for (int t = 0; t < options.frames; ++t) {
    const float time_s = static_cast<float>(t / options.fps);
    const float phase = two_pi * options.stride_hz * time_s;
    const float s = std::sin(phase);
    const float c = std::cos(phase);
    const float heading = omega * time_s;
    Mat3f* local = m.frame_rotations(t);

    // Root: heading about +Y with a small pelvis twist following the legs; the path is the closed-form
    // integral of speed * (sin heading, 0, cos heading).
    local[0] = math::rotation_y(heading + deg(4.0f) * s);
    Vec3f p;
    if (std::abs(omega) > 1e-9f) {
      p.x() = options.speed_mps / omega * (1.0f - std::cos(heading));
      p.z() = options.speed_mps / omega * std::sin(heading);
    } else {
      p.x() = 0.0f;
      p.z() = options.speed_mps * time_s;
    }
    p.y() = options.root_height_m + options.bob_m * std::cos(2.0f * phase);
    m.root_positions[t] = p;

    // Legs: hip flexion swings the thigh forward (+Z), i.e. a negative rotation about +X; the knee
    // flexes (positive about +X) while its leg swings forward.
    const float hip = deg(options.hip_swing_deg) * s;
    local[index(Joint::kLeftHip)] = math::rotation_x(-hip);
    local[index(Joint::kRightHip)] = math::rotation_x(hip);
    const float left_swing = 0.5f + 0.5f * c;
    const float right_swing = 0.5f - 0.5f * c;
    local[index(Joint::kLeftKnee)] = math::rotation_x(deg(options.knee_bend_deg) * left_swing * left_swing);
    local[index(Joint::kRightKnee)] = math::rotation_x(deg(options.knee_bend_deg) * right_swing * right_swing);
    local[index(Joint::kLeftAnkle)] = math::rotation_x(deg(10.0f) * s);
    local[index(Joint::kRightAnkle)] = math::rotation_x(-deg(10.0f) * s);

    // Spine counter-rotates the pelvis twist; the head nods a little.
    local[index(Joint::kSpine1)] = math::rotation_y(-deg(3.0f) * s);
    local[index(Joint::kSpine3)] = math::rotation_x(deg(2.0f) * std::sin(2.0f * phase));
    local[index(Joint::kHead)] = math::rotation_x(deg(3.0f) * c);

    // Arms: lowered from the T-pose about Z, swung about X against the same-side leg, elbows bent
    // forward (about Y).
    const float swing = deg(options.arm_swing_deg) * s;
    local[index(Joint::kLeftShoulder)] = math::rotation_x(swing) * math::rotation_z(-deg(options.arm_down_deg));
    local[index(Joint::kRightShoulder)] = math::rotation_x(-swing) * math::rotation_z(deg(options.arm_down_deg));
    const float elbow = deg(options.elbow_bend_deg);
    local[index(Joint::kLeftElbow)] = math::rotation_y(-(elbow + 0.5f * elbow * s));
    local[index(Joint::kRightElbow)] = math::rotation_y(elbow - 0.5f * elbow * s);
  }
  return m;
}

}  // namespace robustcap::synth
