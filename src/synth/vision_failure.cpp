#include "robustcap/synth/vision_failure.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <limits>

#include "random.h"
#include "robustcap/base/error.h"
#include "robustcap/body/skeleton.h"

namespace robustcap::synth {

using body::kNumLandmarks;

namespace {

constexpr std::array<std::string_view, 4> kKindNames = {"occlude", "out", "dark", "lost"};
constexpr std::array<std::string_view, kNumBodyParts> kPartNames = {"head",     "torso",    "left_arm",
                                                                    "right_arm", "left_leg", "right_leg"};

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

bool parse_int(std::string_view s, int& value) {
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  return ec == std::errc() && ptr == s.data() + s.size();
}

// Confidence weight of an episode at frame t: fades in and out over `ramp` frames.
float ramp_weight(const FailureEpisode& e, int t, int ramp) {
  if (t < e.first_frame || t >= e.end_frame) return 0.0f;
  const float in = static_cast<float>(t - e.first_frame + 1) / static_cast<float>(ramp);
  const float out = static_cast<float>(e.end_frame - t) / static_cast<float>(ramp);
  return std::clamp(std::min(in, out), 0.0f, 1.0f);
}

// Out-of-view sweep: the edge crosses the body in the first third, stays past it in the middle
// third and comes back in the last third.
float sweep_fraction(const FailureEpisode& e, int t) {
  if (t < e.first_frame || t >= e.end_frame) return 0.0f;
  const float u = (static_cast<float>(t - e.first_frame) + 0.5f) / static_cast<float>(e.end_frame - e.first_frame);
  return std::clamp(3.0f * std::min(u, 1.0f - u), 0.0f, 1.0f);
}

void add_scaled(std::vector<FailureEpisode>& out, FailureKind kind, BodyPart part, int first, int length) {
  out.push_back({kind, part, first, first + std::max(1, length)});
}

BodyPart random_limb(std::mt19937_64& rng) {
  constexpr std::array<BodyPart, 4> limbs = {BodyPart::kLeftArm, BodyPart::kRightArm, BodyPart::kLeftLeg,
                                             BodyPart::kRightLeg};
  return limbs[detail::uniform_index(rng, limbs.size())];
}

struct Step {
  FailureKind kind;
  int parts;          // occlusions: how many limbs at once (0 for other kinds)
  double duration_s;  // episode length
  double gap_s;       // clean time after it
};

// Repeats `pattern` (after a clean lead-in) until the clip ends; the whole pattern is squeezed into
// clips shorter than one cycle so every step happens at least once. Later cycles jitter durations.
std::vector<FailureEpisode> schedule(std::span<const Step> pattern, double lead_s, int frames, double fps,
                                     std::mt19937_64& rng) {
  double cycle_s = lead_s;
  for (const Step& s : pattern) cycle_s += s.duration_s + s.gap_s;
  const double clip_s = frames / fps;
  const double squeeze = std::min(1.0, clip_s / cycle_s);
  std::vector<FailureEpisode> out;
  double t_s = lead_s * squeeze;
  for (int cycle = 0;; ++cycle) {
    for (const Step& s : pattern) {
      const double jitter = cycle == 0 ? 1.0 : detail::uniform(rng, 0.8, 1.2);
      const int first = static_cast<int>(std::lround(t_s * fps));
      const int length = std::max(1, static_cast<int>(std::lround(s.duration_s * jitter * squeeze * fps)));
      if (first + length > frames) return out;
      if (s.kind == FailureKind::kOcclude) {
        BodyPart first_part = random_limb(rng);
        add_scaled(out, s.kind, first_part, first, length);
        for (int p = 1; p < s.parts; ++p) {
          BodyPart other = random_limb(rng);
          while (other == first_part) other = random_limb(rng);
          add_scaled(out, s.kind, other, first, length);
        }
      } else {
        add_scaled(out, s.kind, BodyPart::kLeftArm, first, length);
      }
      t_s += (s.duration_s * jitter + s.gap_s) * squeeze;
    }
  }
}

}  // namespace

std::string_view to_string(FailureKind kind) noexcept { return kKindNames[static_cast<std::size_t>(kind)]; }
std::string_view to_string(BodyPart part) noexcept { return kPartNames[static_cast<std::size_t>(part)]; }

bool part_contains(BodyPart part, int n) noexcept {
  switch (part) {
    case BodyPart::kHead: return n <= 10;
    case BodyPart::kTorso: return n == 11 || n == 12 || n == 23 || n == 24;
    case BodyPart::kLeftArm: return n == 11 || n == 13 || n == 15 || n == 17 || n == 19 || n == 21;
    case BodyPart::kRightArm: return n == 12 || n == 14 || n == 16 || n == 18 || n == 20 || n == 22;
    case BodyPart::kLeftLeg: return n == 23 || n == 25 || n == 27 || n == 29 || n == 31;
    case BodyPart::kRightLeg: return n == 24 || n == 26 || n == 28 || n == 30 || n == 32;
  }
  return false;
}

std::string to_string(const FailureEpisode& e) {
  std::string s(to_string(e.kind));
  if (e.kind == FailureKind::kOcclude) s += ":" + std::string(to_string(e.part));
  return s + ":" + std::to_string(e.first_frame) + "-" + std::to_string(e.end_frame);
}

std::vector<FailureEpisode> parse_failure_episodes(std::string_view text) {
  std::vector<FailureEpisode> out;
  text = trim(text);
  if (text.empty()) return out;
  int item_index = 0;
  while (true) {
    ++item_index;
    const std::size_t comma = text.find(',');
    const std::string_view item = trim(text.substr(0, comma));
    const std::string where = "--vision item " + std::to_string(item_index) + " '" + std::string(item) + "'";
    std::vector<std::string_view> fields;
    for (std::string_view rest = item;;) {
      const std::size_t colon = rest.find(':');
      fields.push_back(trim(rest.substr(0, colon)));
      if (colon == std::string_view::npos) break;
      rest = rest.substr(colon + 1);
    }
    FailureEpisode e;
    const auto kind = std::find(kKindNames.begin(), kKindNames.end(), fields[0]);
    if (kind == kKindNames.end()) {
      throw Error(ErrorKind::kFormat, where + ": expected a kind occlude, out, dark or lost, got '" +
                                          std::string(fields[0]) + "'");
    }
    e.kind = static_cast<FailureKind>(kind - kKindNames.begin());
    const std::size_t expected_fields = e.kind == FailureKind::kOcclude ? 3 : 2;
    if (fields.size() != expected_fields) {
      throw Error(ErrorKind::kFormat,
                  where + ": expected " +
                      (e.kind == FailureKind::kOcclude ? std::string("occlude:PART:FIRST-END")
                                                       : std::string(fields[0]) + ":FIRST-END") +
                      ", got " + std::to_string(fields.size()) + " fields");
    }
    if (e.kind == FailureKind::kOcclude) {
      const auto part = std::find(kPartNames.begin(), kPartNames.end(), fields[1]);
      if (part == kPartNames.end()) {
        throw Error(ErrorKind::kFormat, where + ": expected a part head, torso, left_arm, right_arm, left_leg or "
                                                "right_leg, got '" + std::string(fields[1]) + "'");
      }
      e.part = static_cast<BodyPart>(part - kPartNames.begin());
    }
    const std::string_view range = fields.back();
    const std::size_t dash = range.find('-');
    if (dash == std::string_view::npos || !parse_int(range.substr(0, dash), e.first_frame) ||
        !parse_int(range.substr(dash + 1), e.end_frame)) {
      throw Error(ErrorKind::kFormat, where + ": expected a frame range FIRST-END, got '" + std::string(range) + "'");
    }
    if (e.first_frame < 0 || e.end_frame <= e.first_frame) {
      throw Error(ErrorKind::kValue, where + ": expected FIRST-END with 0 <= FIRST < END, got " +
                                         std::to_string(e.first_frame) + "-" + std::to_string(e.end_frame));
    }
    out.push_back(e);
    if (comma == std::string_view::npos) break;
    text = text.substr(comma + 1);
  }
  return out;
}

std::vector<FailureEpisode> preset_failure_episodes(std::string_view preset, int frames, double fps,
                                                    std::mt19937_64& rng) {
  if (preset == "none") return {};
  if (preset == "light") {
    static constexpr std::array<Step, 2> pattern = {{{FailureKind::kOcclude, 1, 0.6, 4.0},
                                                     {FailureKind::kDark, 0, 0.4, 4.0}}};
    return schedule(pattern, 1.0, frames, fps, rng);
  }
  if (preset == "heavy") {
    // One limb occluded: mean confidence about 0.75; two limbs, dark, out of view and lost: below 0.7.
    static constexpr std::array<Step, 5> pattern = {{{FailureKind::kOcclude, 1, 1.5, 0.7},
                                                     {FailureKind::kDark, 0, 1.0, 0.7},
                                                     {FailureKind::kOcclude, 2, 1.2, 0.7},
                                                     {FailureKind::kOut, 0, 1.8, 0.7},
                                                     {FailureKind::kLost, 0, 0.5, 1.0}}};
    return schedule(pattern, 0.5, frames, fps, rng);
  }
  throw Error(ErrorKind::kValue, "--vision: expected none, light, heavy or an episode list, got '" +
                                     std::string(preset) + "'");
}

std::vector<FailureEpisode> failure_episodes_from_text(std::string_view text, int frames, double fps,
                                                       std::mt19937_64& rng) {
  text = trim(text);
  if (text.empty() || text == "none" || text == "light" || text == "heavy") {
    return preset_failure_episodes(text.empty() ? "none" : text, frames, fps, rng);
  }
  if (text.find(':') == std::string_view::npos) return preset_failure_episodes(text, frames, fps, rng);
  return parse_failure_episodes(text);
}

void check_episodes_fit(std::span<const FailureEpisode> episodes, int frames) {
  for (const FailureEpisode& e : episodes) {
    if (e.first_frame < 0 || e.end_frame <= e.first_frame || e.end_frame > frames) {
      throw Error(ErrorKind::kValue, "episode '" + to_string(e) + "' ends at frame " + std::to_string(e.end_frame) +
                                         ", expected a range within 0-" + std::to_string(frames) +
                                         " (the clip's length)");
    }
  }
}

void VisionFailureOptions::validate() const {
  const auto unit = [](const char* field, float v) {
    if (!(v > 0.0f && v < 1.0f)) {
      throw Error(ErrorKind::kValue,
                  std::string("VisionFailureOptions.") + field + ": expected a value in (0, 1), got " + std::to_string(v));
    }
  };
  const auto non_negative = [](const char* field, float v) {
    if (!(v >= 0.0f) || !std::isfinite(v)) {
      throw Error(ErrorKind::kValue,
                  std::string("VisionFailureOptions.") + field + ": expected >= 0, got " + std::to_string(v));
    }
  };
  unit("occluded_median", occluded_median);
  unit("outside_median", outside_median);
  non_negative("ramp_s", ramp_s);
  non_negative("occluded_drift_sd", occluded_drift_sd);
  non_negative("dark_logit_drop", dark_logit_drop);
  non_negative("dark_extra_noise", dark_extra_noise);
  non_negative("out_overshoot", out_overshoot);
  if (!(drift_correlation_time_s > 0.0f)) {
    throw Error(ErrorKind::kValue, "VisionFailureOptions.drift_correlation_time_s: expected > 0, got " +
                                       std::to_string(drift_correlation_time_s));
  }
}

void apply_vision_failures(std::span<const FailureEpisode> episodes, const Camera& camera,
                           const VisionFailureOptions& options, double fps,
                           std::span<const Vec3f> p_camera_landmarks, std::mt19937_64& rng,
                           std::span<Vec3f> kp2d) {
  options.validate();
  const int frames = static_cast<int>(kp2d.size()) / kNumLandmarks;
  check_episodes_fit(episodes, frames);
  const int ramp = std::max(1, static_cast<int>(std::lround(options.ramp_s * fps)));
  const float phi = static_cast<float>(std::exp(-1.0 / (fps * options.drift_correlation_time_s)));
  const float innovation = std::sqrt(1.0f - phi * phi);
  constexpr float kJitterSd = 0.5f;  // logit sd of a failed landmark's confidence around its median
  const float logit_occluded = detail::logit(options.occluded_median);
  const float logit_outside = detail::logit(options.outside_median);
  const float image_centre_x = camera.pixel_to_plane(Vec2f(0.5f * camera.width_px, 0.5f * camera.height_px)).x();

  // Which side each out-of-view episode leaves by: the image edge nearer the body at its start.
  std::vector<bool> leaves_right(episodes.size(), true);
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    if (episodes[i].kind != FailureKind::kOut) continue;
    float sum = 0.0f;
    for (int n = 0; n < kNumLandmarks; ++n) sum += kp2d[static_cast<std::size_t>(episodes[i].first_frame) * kNumLandmarks + n].x();
    leaves_right[i] = sum / kNumLandmarks >= image_centre_x;
  }

  // Detector-guess drift and confidence jitter of every landmark, advanced every frame.
  std::array<Vec2f, kNumLandmarks> drift;
  std::array<float, kNumLandmarks> jitter;
  for (int n = 0; n < kNumLandmarks; ++n) {
    drift[n] = Vec2f(static_cast<float>(detail::normal01(rng)), static_cast<float>(detail::normal01(rng))) *
               options.occluded_drift_sd;
    jitter[n] = kJitterSd * static_cast<float>(detail::normal01(rng));
  }

  for (int t = 0; t < frames; ++t) {
    Vec3f* frame = kp2d.data() + static_cast<std::size_t>(t) * kNumLandmarks;
    const Vec3f* p_camera = p_camera_landmarks.data() + static_cast<std::size_t>(t) * kNumLandmarks;
    if (t > 0) {
      for (int n = 0; n < kNumLandmarks; ++n) {
        const Vec2f step(static_cast<float>(detail::normal01(rng)), static_cast<float>(detail::normal01(rng)));
        drift[n] = phi * drift[n] + innovation * options.occluded_drift_sd * step;
        jitter[n] = phi * jitter[n] + innovation * kJitterSd * static_cast<float>(detail::normal01(rng));
      }
    }
    std::array<float, kNumLandmarks> occluded{};
    float dark = 0.0f;
    bool lost = false;
    float body_x_lo = std::numeric_limits<float>::infinity(), body_x_hi = -body_x_lo;
    for (int n = 0; n < kNumLandmarks; ++n) {
      body_x_lo = std::min(body_x_lo, frame[n].x());
      body_x_hi = std::max(body_x_hi, frame[n].x());
    }
    const float body_width = body_x_hi - body_x_lo;
    // The visible x range on the z = 1 plane, narrowed by out-of-view sweeps.
    float visible_x_lo = -std::numeric_limits<float>::infinity(), visible_x_hi = -visible_x_lo;
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      const FailureEpisode& e = episodes[i];
      switch (e.kind) {
        case FailureKind::kOcclude: {
          const float w = ramp_weight(e, t, ramp);
          for (int n = 0; n < kNumLandmarks; ++n) {
            if (part_contains(e.part, n)) occluded[n] = std::max(occluded[n], w);
          }
          break;
        }
        case FailureKind::kDark: dark = std::max(dark, ramp_weight(e, t, ramp)); break;
        case FailureKind::kLost: lost = lost || (t >= e.first_frame && t < e.end_frame); break;
        case FailureKind::kOut: {
          const float f = sweep_fraction(e, t);
          if (f <= 0.0f) break;
          const float travel = f * (1.0f + options.out_overshoot) * body_width;
          if (leaves_right[i]) {
            visible_x_hi = std::min(visible_x_hi, body_x_hi - travel);
          } else {
            visible_x_lo = std::max(visible_x_lo, body_x_lo + travel);
          }
          break;
        }
      }
    }
    int outside_count = 0;
    for (int n = 0; n < kNumLandmarks; ++n) {
      Vec3f& k = frame[n];
      const float clean = std::clamp(k.z(), 1e-4f, 1.0f - 1e-4f);
      float l = detail::logit(clean);
      bool changed = false;  // untouched landmarks keep their confidence bit for bit
      const bool in_view = p_camera[n].z() > 1e-6f && camera.in_image(Vec2f(k.x(), k.y())) &&
                           k.x() >= visible_x_lo && k.x() <= visible_x_hi;
      if (!in_view) {
        // MediaPipe still reports out-of-image landmarks, extrapolated and with low visibility.
        ++outside_count;
        changed = true;
        l = logit_outside + jitter[n];
        k.x() += drift[n].x();
        k.y() += drift[n].y();
      } else if (occluded[n] > 0.0f) {
        changed = true;
        l = (1.0f - occluded[n]) * l + occluded[n] * (logit_occluded + jitter[n]);
        k.x() += occluded[n] * drift[n].x();
        k.y() += occluded[n] * drift[n].y();
      }
      if (dark > 0.0f) {
        changed = true;
        l -= dark * options.dark_logit_drop;
        k.x() += dark * options.dark_extra_noise * static_cast<float>(detail::normal01(rng));
        k.y() += dark * options.dark_extra_noise * static_cast<float>(detail::normal01(rng));
      }
      if (changed) k.z() = detail::sigmoid(l);
    }
    if (lost || outside_count == kNumLandmarks) {
      // Spec §6.4: no detection -> 33 random image-normalised values, mapped through K^-1, confidence 0.
      for (int n = 0; n < kNumLandmarks; ++n) {
        const float u = static_cast<float>(detail::uniform01(rng)) * static_cast<float>(camera.width_px);
        const float v = static_cast<float>(detail::uniform01(rng)) * static_cast<float>(camera.height_px);
        const Vec2f xy = camera.pixel_to_plane(Vec2f(u, v));
        frame[n] = Vec3f(xy.x(), xy.y(), 0.0f);
      }
    }
  }
}

}  // namespace robustcap::synth
