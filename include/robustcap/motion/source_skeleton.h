#pragma once
// A source motion-capture skeleton (from BVH or ASF/AMC) posed per frame, with its length unit.
//
// Both formats become the same structure: joints with a parent, a rest offset from the parent joint
// (file units, rest pose), and per frame a local rotation relative to the rest pose and a local
// translation. World pose: G_j = G_parent * L_j, p_j = p_parent + G_parent * t_j (metres after the
// unit). In the rest pose every global rotation is the identity, for BVH and ASF alike, so a
// joint's global rotation is directly "how far its bone turned from the rest pose".
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/io/asf_amc.h"
#include "robustcap/io/bvh.h"
#include "robustcap/math/rotation.h"

namespace robustcap::motion {

using math::Mat3d;
using math::Vec3d;

enum class LengthUnit : std::uint8_t { kAuto, kMetres, kCentimetres, kMillimetres, kInches, kCmu };
std::string_view to_string(LengthUnit unit) noexcept;  // "auto", "metres", "cm", "mm", "inches", "cmu"
// Accepts the names above (and "m", "meters"); false for anything else.
bool parse_length_unit(std::string_view text, LengthUnit& unit) noexcept;
// Metres per file unit; CMU's ASF unit is 1/0.45 inch: metres = value * (1/0.45) * 0.0254.
double metres_per_unit(LengthUnit unit) noexcept;  // 0 for kAuto
// The unit that makes a rest skeleton `height_units` tall closest to a 1.7 m adult (log scale).
LengthUnit guess_length_unit(double height_units) noexcept;

struct SourceOptions {
  LengthUnit unit = LengthUnit::kAuto;  // file length unit; kAuto guesses from the skeleton's size
  bool keep_rest_frame = false;         // keep every frame: no rest-pose or leading-transient trimming
  double transient_deg_per_s = 600.0;   // a joint turning faster than this at the start is a transient
  double max_transient_s = 0.5;         // at most this much of the start is trimmed as a transient
  void validate() const;                // throws kValue for a non-positive threshold
};

struct SourceSkeleton {
  std::string source;
  std::vector<std::string> names;
  std::vector<int> parents;             // -1 for the root; parents precede children
  std::vector<Vec3d> rest_offsets;      // file units, from the parent joint
  std::vector<Vec3d> end_sites;         // file units, from the joint (zero when none)
  double fps = 120.0;
  int frames = 0;
  std::vector<Mat3d> local_rotations;     // frames * joints: relative to the rest pose, parent frame
  std::vector<Vec3d> local_translations;  // frames * joints: offset from the parent, file units
  double metres_per_unit = 1.0;
  std::string unit_description;         // "cmu (guessed)", "metres (given)", ...
  bool dropped_rest_frame = false;      // a rest-pose (T-pose) first frame was removed
  int dropped_zero_frames = 0;          // frames whose every channel was exactly zero, removed
  int dropped_transient_frames = 0;     // leading frames of a transient removed (trim_leading_transient)

  int joints() const noexcept { return static_cast<int>(names.size()); }
  // Case-insensitive name lookup; -1 when absent.
  int find(std::string_view name) const noexcept;
  // World pose of one frame in metres: global rotations (relative to rest) and joint positions.
  void world_pose(int frame, std::span<Mat3d> global, std::span<Vec3d> positions_m) const;
  // Rest-pose joint positions in metres, root at the origin.
  void rest_positions(std::span<Vec3d> positions_m) const;
  // Vertical extent of the rest pose (joints and end sites), file units.
  double rest_height_units() const;
};

// True when every channel of the frame (positions included) is exactly zero: exporter padding.
bool is_zero_frame(const io::BvhFile& bvh, int frame);
// True when frame `frame` is a rest pose (T-pose) the motion jumps away from: at most max(8, 15%) of
// the rotation channels are more than 1 degree from zero (CMU's MotionBuilder conversions pose the
// hips at about +-17 degrees and the upper arms at +-5, Daz files a few finger joints), while the
// next frame that is not all zero has at least twice as many such channels (and at least 8) and
// at least three channels jump by more than 10 degrees, which captured motion never does.
bool is_rest_pose_frame(const io::BvhFile& bvh, int frame);

// Drops the leading frames where some joint turns faster than options.transient_deg_per_s, and
// faster than four times the clip's median speed, between consecutive frames (at most
// options.max_transient_s of them): the ramp from a rest pose into the
// first captured pose that some exporters write (CMU's Daz conversions: 4-5 frames at 20-25 degrees
// per frame, at 120 fps). Returns the number dropped (also in s.dropped_transient_frames).
int trim_leading_transient(SourceSkeleton& s, const SourceOptions& options);

// Throws robustcap::Error (kUnsupported) for a joint whose rotation channels are not one of each axis.
SourceSkeleton source_from_bvh(const io::BvhFile& bvh, const SourceOptions& options = {});
// The ASF unit is known: kAuto means inches scaled by `:units length` (CMU: 0.0254 / 0.45 m).
// One joint per bone at the bone's start (the parent's end), plus "root".
SourceSkeleton source_from_asf_amc(const io::AsfSkeleton& asf, const io::AmcMotion& amc,
                                   const SourceOptions& options = {}, double fps = 120.0);

}  // namespace robustcap::motion
