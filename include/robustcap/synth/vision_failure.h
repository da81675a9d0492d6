#pragma once
// Timed, combinable vision-failure episodes applied to synthetic 2D keypoints.
//
// Each episode covers frames [first_frame, end_frame) and changes what a 2D detector would report:
//   occlude:PART:A-B  the part's landmarks lose confidence and drift as a detector's guesses do;
//   out:A-B           the visible image edge sweeps across the person and back: landmarks outside the
//                     image lose confidence; when all are outside the detector loses the person;
//   dark:A-B          a dark or blurred stretch: every confidence falls;
//   lost:A-B          the detector loses the person: 33 random values in [0,1) image-normalised,
//                     mapped through K^-1, confidence 0 (spec §6.4).
// Landmarks outside the image (bounds from K and the image size) lose confidence on every frame.
#include <cstdint>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/synth/camera.h"

namespace robustcap::synth {

enum class FailureKind : std::uint8_t { kOcclude, kOut, kDark, kLost };
enum class BodyPart : std::uint8_t { kHead, kTorso, kLeftArm, kRightArm, kLeftLeg, kRightLeg };
inline constexpr int kNumBodyParts = 6;

std::string_view to_string(FailureKind kind) noexcept;  // "occlude", "out", "dark", "lost"
std::string_view to_string(BodyPart part) noexcept;     // "head", "torso", "left_arm", ...
// Whether landmark n (0..32) belongs to the part: head 0-10; torso 11 12 23 24; left arm 11 13 15 17
// 19 21; right arm 12 14 16 18 20 22; left leg 23 25 27 29 31; right leg 24 26 28 30 32.
bool part_contains(BodyPart part, int landmark) noexcept;

struct FailureEpisode {
  FailureKind kind = FailureKind::kOcclude;
  BodyPart part = BodyPart::kLeftArm;  // only for kOcclude
  int first_frame = 0;                 // first affected frame
  int end_frame = 0;                   // one past the last affected frame
  bool operator==(const FailureEpisode&) const = default;
};
// "occlude:left_arm:120-200", "dark:300-360" (end exclusive).
std::string to_string(const FailureEpisode& episode);

// Parses a comma-separated list ("occlude:left_arm:120-200,dark:300-360,lost:400-430,out:500-560").
// Throws robustcap::Error(kFormat or kValue) naming the item: "--vision item 2 'dark:360-300':
// expected FIRST-END with END > FIRST, got 360-300". An empty text gives no episodes.
std::vector<FailureEpisode> parse_failure_episodes(std::string_view text);
// `none`, `light` (short single-limb occlusions, one brief dark stretch: ~10% of frames) or `heavy`
// (occlusions of one and two parts, dark, out-of-view and lost stretches over about half the clip,
// so the per-frame mean confidence visits < 0.7, 0.7-0.8 and >= 0.8). Throws kValue for other names.
std::vector<FailureEpisode> preset_failure_episodes(std::string_view preset, int frames, double fps,
                                                    std::mt19937_64& rng);
// A preset name or an episode list; "" and "none" give no episodes.
std::vector<FailureEpisode> failure_episodes_from_text(std::string_view text, int frames, double fps,
                                                       std::mt19937_64& rng);
// Throws robustcap::Error(kValue) when an episode ends after `frames`: "episode 'lost:400-430' ends
// at frame 430, expected <= 300 (the clip's length)".
void check_episodes_fit(std::span<const FailureEpisode> episodes, int frames);

struct VisionFailureOptions {
  float ramp_s = 0.1f;                 // confidence fades in and out over this time at episode edges
  float occluded_median = 0.12f;       // median confidence of an occluded landmark
  float occluded_drift_sd = 0.04f;     // sd (z = 1 plane) of an occluded landmark's drift
  float drift_correlation_time_s = 0.3f;  // time constant of that drift
  float outside_median = 0.08f;        // median confidence of a landmark outside the image
  float dark_logit_drop = 3.0f;        // logit-space drop of every confidence in a dark stretch
  float dark_extra_noise = 0.01f;      // extra position noise sd (z = 1 plane) in a dark stretch (blur)
  float out_overshoot = 0.2f;          // the image edge sweeps this fraction of the body width past it
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

// Applies the episodes to kp2d[t * 33 + n] = (x, y, conf) already projected with clean confidences.
// `p_camera_landmarks` are the true camera-frame landmarks (frames * 33) used for the in-image test.
void apply_vision_failures(std::span<const FailureEpisode> episodes, const Camera& camera,
                           const VisionFailureOptions& options, double fps,
                           std::span<const Vec3f> p_camera_landmarks, std::mt19937_64& rng,
                           std::span<Vec3f> kp2d);

}  // namespace robustcap::synth
