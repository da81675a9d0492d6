#include "robustcap/motion/motion_file.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "robustcap/base/error.h"
#include "robustcap/io/asf_amc.h"
#include "robustcap/motion/amass.h"

namespace robustcap::motion {
namespace {

std::string lower_extension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return ext;
}

// The skeleton of an .amc: the .asf named like the file or like a prefix of it up to an underscore
// (CMU: "01_01.amc" -> "01.asf"; HDM05: "HDM_bd_kick_001_120.amc" -> "HDM_bd.asf"), longest name
// first, beside the file or in a sibling "asf" folder (HDM05's amc/ + asf/ layout); else the only
// .asf beside it.
std::filesystem::path find_asf(const std::filesystem::path& amc) {
  const std::filesystem::path dir = amc.has_parent_path() ? amc.parent_path() : std::filesystem::path(".");
  const std::string stem = amc.stem().string();
  std::vector<std::string> names = {stem};
  for (std::size_t i = stem.size(); i-- > 0;) {
    if (stem[i] == '_') names.push_back(stem.substr(0, i));
  }
  std::vector<std::filesystem::path> candidates;
  for (const auto& folder : {dir, dir.parent_path() / "asf"}) {
    for (const auto& name : names) candidates.push_back(folder / (name + ".asf"));
  }
  for (const auto& c : candidates) {
    if (std::filesystem::exists(c)) return c;
  }
  std::vector<std::filesystem::path> all;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (lower_extension(entry.path()) == ".asf") all.push_back(entry.path());
  }
  if (all.size() == 1) return all[0];
  throw Error(ErrorKind::kMissing, amc.filename().string() + ": no skeleton: expected " + names.back() +
                                       ".asf (or another prefix of the name) beside it or in ../asf, or --asf FILE; got " +
                                       std::to_string(all.size()) + " .asf files in " + dir.string());
}

}  // namespace

void LoadOptions::validate() const {
  if (!(amc_fps > 0)) throw Error(ErrorKind::kUsage, "expected an AMC frame rate > 0, got " + std::to_string(amc_fps));
  retarget.validate();
}

Motion load_motion(const std::filesystem::path& path, const body::BodyModel& body, const LoadOptions& options,
                   LoadReport* report) {
  options.validate();
  LoadReport local;
  const std::string ext = lower_extension(path);
  SourceOptions source_options;
  source_options.unit = options.unit;
  source_options.keep_rest_frame = options.keep_rest_frame;
  Motion motion;
  if (ext == ".bvh" || ext == ".amc") {
    SourceSkeleton source;
    if (ext == ".bvh") {
      local.kind = "bvh";
      const io::BvhFile bvh = io::read_bvh(path);
      local.warnings = bvh.warnings;
      source = source_from_bvh(bvh, source_options);
    } else {
      local.kind = "asf/amc";
      const std::filesystem::path asf_path = options.asf.empty() ? find_asf(path) : options.asf;
      const io::AsfSkeleton asf = io::read_asf(asf_path);
      source = source_from_asf_amc(asf, io::read_amc(path, asf), source_options, options.amc_fps);
    }
    motion = retarget(source, body, options.retarget, &local.retarget);
    local.flavour = std::string(to_string(local.retarget.flavour));
    local.unit = source.unit_description;
    local.dropped_rest_frame = source.dropped_rest_frame;
    local.dropped_zero_frames = source.dropped_zero_frames;
    local.dropped_transient_frames = source.dropped_transient_frames;
  } else if (ext == ".npz") {
    local.kind = "amass";
    local.flavour = "smpl-amass";
    motion = read_amass(path, body);
  } else {
    throw Error(ErrorKind::kUsage, path.string() + ": expected a .bvh, .amc or .npz motion, got '" + ext + "'");
  }
  motion.source = path.filename().string();
  if (report) *report = local;
  return motion;
}

io::BvhFile body_motion_to_bvh(const Motion& motion, const body::BodyModel& body) {
  io::BvhFile file;
  file.source = motion.source;
  file.frame_time_s = 1.0 / motion.fps;
  file.frames = motion.frames();
  // Depth-first order of the body tree (children in index order).
  std::vector<int> order;
  std::vector<int> bvh_index(body::kNumJoints, -1);
  std::vector<int> stack = {0};
  while (!stack.empty()) {
    const int j = stack.back();
    stack.pop_back();
    bvh_index[j] = static_cast<int>(order.size());
    order.push_back(j);
    for (int c = body::kNumJoints - 1; c > j; --c) {
      if (body::kParents[c] == j) stack.push_back(c);
    }
  }
  using io::BvhChannel;
  for (int j : order) {
    io::BvhJoint joint;
    joint.name = std::string(body::joint_name(j));
    joint.parent = body::kParents[j] < 0 ? -1 : bvh_index[body::kParents[j]];
    joint.offset = body.bones()[j].cast<double>();
    if (j == 0) joint.offset.setZero();  // the root position channels carry the pelvis
    if (j == 0) joint.channels = {BvhChannel::kXposition, BvhChannel::kYposition, BvhChannel::kZposition};
    joint.channels.insert(joint.channels.end(), {BvhChannel::kZrotation, BvhChannel::kXrotation, BvhChannel::kYrotation});
    joint.first_channel = file.channel_count;
    file.channel_count += static_cast<int>(joint.channels.size());
    bool leaf = true;
    for (int c = 0; c < body::kNumJoints; ++c) leaf = leaf && body::kParents[c] != j;
    if (leaf) {
      joint.has_end_site = true;
      joint.end_site = 0.5 * body.bones()[j].cast<double>();
    }
    file.joints.push_back(std::move(joint));
  }
  file.values.resize(static_cast<std::size_t>(file.frames) * file.channel_count);
  constexpr double kRadToDeg = 180.0 / std::numbers::pi;
  for (int f = 0; f < file.frames; ++f) {
    double* v = file.values.data() + static_cast<std::size_t>(f) * file.channel_count;
    const Mat3f* r = motion.frame_rotations(f);
    for (std::size_t k = 0; k < order.size(); ++k) {
      const int j = order[k];
      const io::BvhJoint& joint = file.joints[k];
      int c = joint.first_channel;
      if (j == 0) {
        for (int a = 0; a < 3; ++a) v[c++] = motion.root_positions[f][a];
      }
      const math::Vec3d zxy = math::matrix_to_euler(Mat3d(r[j].cast<double>()), math::EulerOrder::kZXY);
      for (int a = 0; a < 3; ++a) v[c++] = zxy[a] * kRadToDeg;
    }
  }
  return file;
}

void save_motion(const std::filesystem::path& path, const Motion& motion, const body::BodyModel& body) {
  const std::string ext = lower_extension(path);
  if (ext == ".bvh") {
    io::write_bvh(path, body_motion_to_bvh(motion, body));
  } else if (ext == ".npz") {
    write_amass(path, motion, body);
  } else {
    throw Error(ErrorKind::kUsage, path.string() + ": expected an output ending in .bvh or .npz, got '" + ext + "'");
  }
}

}  // namespace robustcap::motion
