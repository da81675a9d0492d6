#pragma once
// Raw BVH (Biovision hierarchy) files: any hierarchy, End Sites, 3 or 6 channels per joint in any
// order, LF or CRLF line ends. No body knowledge: the joints, offsets, channels and per-frame
// channel values exactly as the file holds them (angles in degrees, lengths in file units).
//
// Errors are robustcap::Error naming the file and line: "walk.bvh:12: expected a channel name
// (Xposition ... Zrotation), got 'Wrotation'".
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/math/rotation.h"

namespace robustcap::io {

enum class BvhChannel : std::uint8_t { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };
std::string_view to_string(BvhChannel channel) noexcept;  // "Xposition" ...
constexpr bool is_rotation(BvhChannel c) noexcept { return c >= BvhChannel::kXrotation; }

struct BvhJoint {
  std::string name;
  int parent = -1;                                   // index into BvhSkeleton::joints, -1 for the root
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // from the parent joint, file units
  std::vector<BvhChannel> channels;                  // in file order (0, 3 or 6)
  int first_channel = 0;                             // index of channels[0] within a frame line
  bool has_end_site = false;
  Eigen::Vector3d end_site = Eigen::Vector3d::Zero();  // End Site offset (when has_end_site)

  // The rotation channels' order (e.g. kZXY for "Zrotation Xrotation Yrotation"); false when the
  // joint does not have exactly three distinct rotation channels.
  bool rotation_order(math::EulerOrder& order) const noexcept;
};

struct BvhFile {
  std::string source;              // file name for messages
  std::vector<BvhJoint> joints;    // depth-first file order: parents before children
  int channel_count = 0;           // values per frame line
  double frame_time_s = 1.0 / 120; // "Frame Time:"
  int frames = 0;
  std::vector<double> values;      // frames * channel_count, frame-major, as written
  std::vector<std::string> warnings;  // what was off but read anyway ("f.bvh:32: 'Frames: 90' but 88 frame lines ...")

  double fps() const noexcept { return 1.0 / frame_time_s; }
  const double* frame(int f) const noexcept { return values.data() + static_cast<std::size_t>(f) * channel_count; }
  // Index of the joint with this exact name, or -1.
  int find_joint(std::string_view name) const noexcept;
};

// Parses BVH text; `name` names the source in messages. Throws robustcap::Error (kFormat for syntax,
// a truncated hierarchy or a frame line with the wrong number of values, kValue for NaN/infinite
// values or a frame time <= 0). Read the way Blender reads them, with a line in `warnings`: a
// 'Frames:' count that disagrees with the data lines (the data lines win) and a last frame line
// cut short (dropped). Tabs, CRLF line ends and non-UTF-8 bytes in names or comments are fine.
BvhFile parse_bvh(std::string_view text, std::string_view name);
BvhFile read_bvh(const std::filesystem::path& path);

// Standard BVH text (tabs, "End Site", 6-digit-plus values); parse_bvh(format_bvh(f)) == f up to the
// printed precision (%.9g: exact for float data, 1e-9 relative for double).
std::string format_bvh(const BvhFile& file);
void write_bvh(const std::filesystem::path& path, const BvhFile& file);

}  // namespace robustcap::io
