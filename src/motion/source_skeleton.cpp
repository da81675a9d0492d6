#include "robustcap/motion/source_skeleton.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "robustcap/base/error.h"

namespace robustcap::motion {
namespace {

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    auto low = [](char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; };
    if (low(a[i]) != low(b[i])) return false;
  }
  return true;
}

constexpr double kCmuMetresPerUnit = (1.0 / 0.45) * 0.0254;

void resolve_unit(SourceSkeleton& s, LengthUnit unit) {
  if (unit == LengthUnit::kAuto) {
    const LengthUnit guessed = guess_length_unit(s.rest_height_units());
    s.metres_per_unit = metres_per_unit(guessed);
    s.unit_description = std::string(to_string(guessed)) + " (guessed from a rest height of " +
                         std::to_string(s.rest_height_units()) + " units)";
  } else {
    s.metres_per_unit = metres_per_unit(unit);
    s.unit_description = std::string(to_string(unit)) + " (given)";
  }
}

}  // namespace

std::string_view to_string(LengthUnit unit) noexcept {
  switch (unit) {
    case LengthUnit::kAuto: return "auto";
    case LengthUnit::kMetres: return "metres";
    case LengthUnit::kCentimetres: return "cm";
    case LengthUnit::kMillimetres: return "mm";
    case LengthUnit::kInches: return "inches";
    case LengthUnit::kCmu: return "cmu";
  }
  return "?";
}

bool parse_length_unit(std::string_view text, LengthUnit& unit) noexcept {
  struct Name {
    std::string_view text;
    LengthUnit unit;
  };
  static constexpr Name kNames[] = {{"auto", LengthUnit::kAuto},      {"metres", LengthUnit::kMetres},
                                    {"meters", LengthUnit::kMetres},  {"m", LengthUnit::kMetres},
                                    {"cm", LengthUnit::kCentimetres}, {"mm", LengthUnit::kMillimetres},
                                    {"inches", LengthUnit::kInches},  {"in", LengthUnit::kInches},
                                    {"cmu", LengthUnit::kCmu}};
  for (const Name& n : kNames) {
    if (iequals(text, n.text)) {
      unit = n.unit;
      return true;
    }
  }
  return false;
}

double metres_per_unit(LengthUnit unit) noexcept {
  switch (unit) {
    case LengthUnit::kAuto: return 0.0;
    case LengthUnit::kMetres: return 1.0;
    case LengthUnit::kCentimetres: return 0.01;
    case LengthUnit::kMillimetres: return 0.001;
    case LengthUnit::kInches: return 0.0254;
    case LengthUnit::kCmu: return kCmuMetresPerUnit;
  }
  return 0.0;
}

LengthUnit guess_length_unit(double height_units) noexcept {
  // Adults are 1.5-2.0 m; the candidates are at least a factor 2.2 apart, so the nearest in log
  // scale is unambiguous for any plausible body.
  constexpr double kTypicalHeightM = 1.7;
  LengthUnit best = LengthUnit::kMetres;
  double best_error = 1e300;
  for (LengthUnit u : {LengthUnit::kMetres, LengthUnit::kCentimetres, LengthUnit::kMillimetres, LengthUnit::kInches,
                       LengthUnit::kCmu}) {
    const double err = std::abs(std::log(std::max(height_units, 1e-12) * metres_per_unit(u) / kTypicalHeightM));
    if (err < best_error) {
      best_error = err;
      best = u;
    }
  }
  return best;
}

int SourceSkeleton::find(std::string_view name) const noexcept {
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (iequals(names[i], name)) return static_cast<int>(i);
  }
  return -1;
}

void SourceSkeleton::world_pose(int frame, std::span<Mat3d> global, std::span<Vec3d> positions_m) const {
  const std::size_t n = names.size();
  const Mat3d* L = local_rotations.data() + static_cast<std::size_t>(frame) * n;
  const Vec3d* t = local_translations.data() + static_cast<std::size_t>(frame) * n;
  for (std::size_t j = 0; j < n; ++j) {
    const int p = parents[j];
    if (p < 0) {
      global[j] = L[j];
      positions_m[j] = t[j] * metres_per_unit;
    } else {
      global[j] = global[p] * L[j];
      positions_m[j] = positions_m[p] + global[p] * (t[j] * metres_per_unit);
    }
  }
}

void SourceSkeleton::rest_positions(std::span<Vec3d> positions_m) const {
  for (std::size_t j = 0; j < names.size(); ++j) {
    const int p = parents[j];
    positions_m[j] = p < 0 ? Vec3d::Zero() : Vec3d(positions_m[p] + rest_offsets[j] * metres_per_unit);
  }
}

double SourceSkeleton::rest_height_units() const {
  std::vector<Vec3d> p(names.size());
  double lo = 0, hi = 0;
  for (std::size_t j = 0; j < names.size(); ++j) {
    p[j] = parents[j] < 0 ? Vec3d::Zero() : Vec3d(p[parents[j]] + rest_offsets[j]);
    const Vec3d e = p[j] + end_sites[j];
    lo = std::min({lo, p[j].y(), e.y()});
    hi = std::max({hi, p[j].y(), e.y()});
  }
  return hi - lo;
}

bool is_zero_frame(const io::BvhFile& bvh, int frame) {
  const double* v = bvh.frame(frame);
  return std::all_of(v, v + bvh.channel_count, [](double x) { return x == 0.0; });
}

bool is_rest_pose_frame(const io::BvhFile& bvh, int frame) {
  int next = frame + 1;
  while (next < bvh.frames && is_zero_frame(bvh, next)) ++next;
  if (next >= bvh.frames || is_zero_frame(bvh, frame)) return false;
  constexpr double kTurnedDeg = 1.0;  // a channel further than this from its rest value is "posed"
  constexpr double kJumpDeg = 10.0;   // no captured motion turns this far between two frames
  const double* rest = bvh.frame(frame);
  const double* after = bvh.frame(next);
  int rotation_channels = 0, posed_rest = 0, posed_after = 0, jumps = 0;
  for (const io::BvhJoint& j : bvh.joints) {
    for (std::size_t c = 0; c < j.channels.size(); ++c) {
      if (!io::is_rotation(j.channels[c])) continue;
      const int k = j.first_channel + static_cast<int>(c);
      ++rotation_channels;
      posed_rest += std::abs(rest[k]) > kTurnedDeg ? 1 : 0;
      posed_after += std::abs(after[k]) > kTurnedDeg ? 1 : 0;
      jumps += std::abs(after[k] - rest[k]) > kJumpDeg ? 1 : 0;
    }
  }
  // A rest pose leaves nearly every channel at zero (CMU's MotionBuilder files pose the hips at
  // -+17 degrees and the upper arms at -+5; Daz files a few finger joints), and the motion jumps
  // away from it in one frame: at least three channels by more than 10 degrees, with at least
  // twice as many channels posed afterwards.
  const int allowed = std::max(8, rotation_channels * 15 / 100);
  return posed_rest <= allowed && posed_after >= 2 * std::max(posed_rest, 4) && jumps >= 3;
}

void SourceOptions::validate() const {
  if (!(transient_deg_per_s > 0) || !std::isfinite(transient_deg_per_s))
    throw Error(ErrorKind::kValue, "SourceOptions.transient_deg_per_s: expected > 0, got " + std::to_string(transient_deg_per_s));
  if (!(max_transient_s >= 0) || !std::isfinite(max_transient_s))
    throw Error(ErrorKind::kValue, "SourceOptions.max_transient_s: expected >= 0, got " + std::to_string(max_transient_s));
}

int trim_leading_transient(SourceSkeleton& s, const SourceOptions& options) {
  const std::size_t n = s.names.size();
  if (s.frames < 3) return 0;
  // Largest joint turn between frame f and f + 1.
  std::vector<double> step(static_cast<std::size_t>(s.frames - 1), 0.0);
  for (int f = 0; f + 1 < s.frames; ++f) {
    for (std::size_t j = 0; j < n; ++j) {
      const Mat3d& a = s.local_rotations[static_cast<std::size_t>(f) * n + j];
      const Mat3d& b = s.local_rotations[static_cast<std::size_t>(f + 1) * n + j];
      const double cos_angle = std::clamp(((a.transpose() * b).trace() - 1.0) * 0.5, -1.0, 1.0);
      step[static_cast<std::size_t>(f)] = std::max(step[static_cast<std::size_t>(f)], std::acos(cos_angle));
    }
  }
  // A transient is faster than the threshold and than four times the clip's median speed: a clip
  // that is fast throughout (arms swung in circles) keeps its start.
  std::vector<double> sorted = step;
  const std::size_t middle = sorted.size() / 2;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(middle), sorted.end());
  const double threshold =
      std::max(options.transient_deg_per_s * std::numbers::pi / 180.0 / s.fps, 4.0 * sorted[middle]);
  const int max_trim = static_cast<int>(options.max_transient_s * s.fps);
  int first = 0;
  while (first < max_trim && first + 2 < s.frames && step[static_cast<std::size_t>(first)] > threshold) ++first;
  if (first == 0) return 0;
  s.local_rotations.erase(s.local_rotations.begin(), s.local_rotations.begin() + static_cast<std::ptrdiff_t>(first * n));
  s.local_translations.erase(s.local_translations.begin(),
                             s.local_translations.begin() + static_cast<std::ptrdiff_t>(first * n));
  s.frames -= first;
  s.dropped_transient_frames = first;
  return first;
}

SourceSkeleton source_from_bvh(const io::BvhFile& bvh, const SourceOptions& options) {
  options.validate();
  SourceSkeleton s;
  s.source = bvh.source;
  s.fps = bvh.fps();
  const std::size_t n = bvh.joints.size();
  std::vector<math::EulerOrder> orders(n);
  std::vector<std::array<int, 3>> rotation_channel(n), position_channel(n);
  for (std::size_t j = 0; j < n; ++j) {
    const io::BvhJoint& joint = bvh.joints[j];
    s.names.push_back(joint.name);
    s.parents.push_back(joint.parent);
    s.rest_offsets.push_back(joint.offset);
    s.end_sites.push_back(joint.has_end_site ? joint.end_site : Vec3d::Zero());
    if (!joint.rotation_order(orders[j])) {
      throw Error(ErrorKind::kUnsupported, bvh.source + ": joint '" + joint.name +
                                               "': expected one X, Y and Z rotation channel, got " +
                                               std::to_string(joint.channels.size()) + " channels");
    }
    position_channel[j] = {-1, -1, -1};
    int r = 0;
    for (std::size_t c = 0; c < joint.channels.size(); ++c) {
      const int idx = joint.first_channel + static_cast<int>(c);
      if (io::is_rotation(joint.channels[c])) {
        rotation_channel[j][r++] = idx;
      } else {
        position_channel[j][static_cast<int>(joint.channels[c])] = idx;
      }
    }
  }
  // Frames whose every channel is exactly zero are exporter padding (CMU 07_12 frame 1, 09_10
  // frames 1-4, right after the rest pose), never a pose: they are dropped wherever they are.
  std::vector<int> kept;
  kept.reserve(static_cast<std::size_t>(bvh.frames));
  for (int f = 0; f < bvh.frames; ++f) {
    if (is_zero_frame(bvh, f)) {
      ++s.dropped_zero_frames;
    } else {
      kept.push_back(f);
    }
  }
  if (!options.keep_rest_frame && kept.size() > 1 && is_rest_pose_frame(bvh, kept[0])) {
    kept.erase(kept.begin());
    s.dropped_rest_frame = true;
  }
  s.frames = static_cast<int>(kept.size());
  s.local_rotations.resize(static_cast<std::size_t>(s.frames) * n);
  s.local_translations.resize(static_cast<std::size_t>(s.frames) * n);
  const double kDeg = std::numbers::pi / 180.0;
  for (int f = 0; f < s.frames; ++f) {
    const double* v = bvh.frame(kept[f]);
    for (std::size_t j = 0; j < n; ++j) {
      const Vec3d angles(v[rotation_channel[j][0]] * kDeg, v[rotation_channel[j][1]] * kDeg,
                         v[rotation_channel[j][2]] * kDeg);
      s.local_rotations[f * n + j] = math::euler_to_matrix(angles, orders[j]);
      // Position channels add to the OFFSET (Blender's reading), which for CMU's zero root offset
      // is the same as replacing it.
      Vec3d t = bvh.joints[j].offset;
      for (int k = 0; k < 3; ++k) {
        if (position_channel[j][k] >= 0) t[k] += v[position_channel[j][k]];
      }
      s.local_translations[f * n + j] = t;
    }
  }
  resolve_unit(s, options.unit);
  if (!options.keep_rest_frame) trim_leading_transient(s, options);
  return s;
}

SourceSkeleton source_from_asf_amc(const io::AsfSkeleton& asf, const io::AmcMotion& amc, const SourceOptions& options,
                                   double fps) {
  options.validate();
  if (!(fps > 0)) throw Error(ErrorKind::kValue, amc.source + ": expected a frame rate > 0, got " + std::to_string(fps));
  SourceSkeleton s;
  s.source = amc.source;
  s.fps = fps;
  const std::size_t n = asf.bones.size() + 1;
  s.names.push_back("root");
  s.parents.push_back(-1);
  s.rest_offsets.push_back(Vec3d::Zero());
  std::vector<Vec3d> bone_vector(asf.bones.size());
  for (std::size_t b = 0; b < asf.bones.size(); ++b) bone_vector[b] = asf.bones[b].direction * asf.bones[b].length;
  s.end_sites.push_back(Vec3d::Zero());
  for (std::size_t b = 0; b < asf.bones.size(); ++b) {
    const io::AsfBone& bone = asf.bones[b];
    s.names.push_back(bone.name);
    s.parents.push_back(bone.parent + 1);
    // The joint sits at the bone's start, which is the parent bone's end.
    s.rest_offsets.push_back(bone.parent < 0 ? Vec3d::Zero() : bone_vector[bone.parent]);
    bool has_child = false;
    for (const io::AsfBone& other : asf.bones) has_child = has_child || other.parent == static_cast<int>(b);
    s.end_sites.push_back(has_child ? Vec3d::Zero() : bone_vector[b]);
    for (io::AsfDof d : bone.dofs) {
      if (d == io::AsfDof::kTx || d == io::AsfDof::kTy || d == io::AsfDof::kTz || d == io::AsfDof::kLength) {
        throw Error(ErrorKind::kUnsupported, asf.source + ": bone '" + bone.name + "' has dof '" +
                                                 std::string(io::to_string(d)) +
                                                 "': only rotational dofs (rx ry rz) are supported on bones");
      }
    }
  }
  s.frames = amc.frames;
  s.local_rotations.resize(static_cast<std::size_t>(s.frames) * n);
  s.local_translations.resize(static_cast<std::size_t>(s.frames) * n);
  const Mat3d C_root = io::asf_rotation(asf.root_orientation_rad, asf.root_axis_order);
  std::vector<Mat3d> C(asf.bones.size());
  for (std::size_t b = 0; b < asf.bones.size(); ++b) C[b] = io::asf_rotation(asf.bones[b].axis_rad, asf.bones[b].axis_order);
  for (int f = 0; f < s.frames; ++f) {
    const double* v = amc.frame(f);
    Vec3d root_t = asf.root_position;
    Vec3d root_r = Vec3d::Zero();
    bool root_has_translation = false;
    for (std::size_t k = 0; k < asf.root_order.size(); ++k) {
      const int d = static_cast<int>(asf.root_order[k]);
      if (d < 3) {
        if (!root_has_translation) root_t = Vec3d::Zero();
        root_has_translation = true;
        root_t[d] = v[k];
      } else {
        root_r[d - 3] = v[k];
      }
    }
    // The root and every bone rotate in their own axis frame C: world-aligned L = C M C^T
    // (the Acclaim convention).
    s.local_rotations[f * n] = C_root * io::asf_rotation(root_r, asf.root_axis_order) * C_root.transpose();
    s.local_translations[f * n] = root_t;
    for (std::size_t b = 0; b < asf.bones.size(); ++b) {
      const io::AsfBone& bone = asf.bones[b];
      Vec3d angles = Vec3d::Zero();
      for (std::size_t k = 0; k < bone.dofs.size(); ++k) {
        angles[static_cast<int>(bone.dofs[k]) - 3] = v[amc.bone_first_value[b] + k];
      }
      s.local_rotations[f * n + b + 1] = C[b] * io::asf_rotation(angles, bone.axis_order) * C[b].transpose();
      s.local_translations[f * n + b + 1] = s.rest_offsets[b + 1];
    }
  }
  if (options.unit == LengthUnit::kAuto) {
    s.metres_per_unit = 0.0254 / asf.length_unit;
    s.unit_description = "inches / " + std::to_string(asf.length_unit) + " (from the ASF :units length)";
  } else {
    resolve_unit(s, options.unit);
  }
  if (!options.keep_rest_frame) trim_leading_transient(s, options);
  return s;
}

}  // namespace robustcap::motion
