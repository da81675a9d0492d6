// robustcap info: what a motion or array file holds.
#include <cmath>
#include <cstdio>
#include <string>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/io/asf_amc.h"
#include "robustcap/io/bvh.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/amass.h"
#include "robustcap/motion/floor_placement.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/retarget.h"
#include "robustcap/motion/source_skeleton.h"

namespace robustcap::cli {
namespace {

std::string extension_of(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  for (char& c : ext) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return ext;
}

void print_clip(int frames, double fps) {
  std::printf("frames: %d\nfps: %g\nduration_s: %.6f\n", frames, fps, frames > 0 ? (frames - 1) / fps : 0.0);
}

// Where the motion stands on the built-in body (docs/output-frame.md): the lowest sole and the lowest
// joint over the take above the file's ground plane (y = 0 in a Y-up BVH, z = 0 in a Z-up AMASS
// file), and how far the first root is from the vertical axis through the origin.
void print_placement(const motion::Motion& m) {
  if (m.frames() == 0) return;
  const body::BodyModel body = body::BodyModel::default_body();
  const math::Vec3f& root = m.root_positions.front();
  // Four decimals: a value that rounds to zero prints as 0.0000, not -0.0000.
  const auto shown = [](double v) { return std::abs(v) < 5e-5 ? 0.0 : v; };
  std::printf("lowest_sole_m: %.4f\nlowest_joint_m: %.4f\nfirst_root_horizontal_m: %.4f\n",
              shown(motion::lowest_sole_height(m, body)), shown(motion::lowest_joint_height(m, body)),
              shown(std::hypot(root.x(), root.z())));
}

int run_info(const std::string& path, const std::string& asf) {
  const std::filesystem::path file(path);
  const std::string ext = extension_of(file);
  if (ext == ".bvh") {
    const io::BvhFile bvh = io::read_bvh(file);
    std::printf("kind: bvh\n");
    print_clip(bvh.frames, bvh.fps());
    const motion::SourceSkeleton source = motion::source_from_bvh(bvh, {.unit = motion::LengthUnit::kAuto, .keep_rest_frame = true});
    std::printf("joints: %d\nchannels: %d\n", source.joints(), bvh.channel_count);
    try {
      std::printf("flavour: %s\n", std::string(motion::to_string(motion::detect_flavour(source))).c_str());
    } catch (const Error&) {
      std::printf("flavour: unknown\n");
    }
    std::printf("unit: %s\n", source.unit_description.c_str());
    std::printf("rest_pose_first_frame: %s\n", motion::is_rest_pose_frame(bvh, 0) ? "yes" : "no");
    for (const std::string& w : bvh.warnings) std::printf("warning: %s\n", w.c_str());
    // What a reader of the motion keeps (robustcap convert, dataset build): the body's frames.
    const motion::SourceSkeleton kept = motion::source_from_bvh(bvh);
    std::printf("motion_frames: %d (dropped: %s rest frame, %d all-zero, %d transient)\n", kept.frames,
                kept.dropped_rest_frame ? "1" : "0", kept.dropped_zero_frames, kept.dropped_transient_frames);
    try {
      print_placement(motion::load_motion(file, body::BodyModel::default_body()));
    } catch (const Error&) {
      // A skeleton the retargeter cannot map: the lines above say what the file is.
    }
  } else if (ext == ".asf") {
    const io::AsfSkeleton skeleton = io::read_asf(file);
    std::printf("kind: asf\nname: %s\nbones: %zu\nlength_unit: %g\nangles: %s\n", skeleton.name.c_str(),
                skeleton.bones.size(), skeleton.length_unit, skeleton.angles_in_degrees ? "deg" : "rad");
  } else if (ext == ".amc") {
    motion::LoadOptions options;
    options.asf = asf;
    const motion::Motion m = motion::load_motion(file, body::BodyModel::default_body(), options);
    std::printf("kind: amc\n");
    print_clip(m.frames(), m.fps);
    std::printf("joints: 24\nflavour: cmu-asf\n");
    print_placement(m);
  } else if (ext == ".npz") {
    const io::NpzFile npz = io::read_npz(file);
    std::printf("kind: npz\narrays: %zu\n", npz.entries().size());
    for (const auto& [name, array] : npz.entries()) {
      std::printf("  %s: %s %s\n", name.c_str(), array.descr().c_str(), array.shape_text().c_str());
    }
    if (motion::is_amass_layout(npz)) {
      const motion::Motion m = motion::motion_from_amass(npz, body::BodyModel::default_body());
      std::printf("layout: amass\n");
      print_clip(m.frames(), m.fps);
      std::printf("joints: 24\n");
      print_placement(m);
    }
  } else {
    throw Error(ErrorKind::kUsage, path + ": expected a .bvh, .asf, .amc or .npz file, got '" + ext + "'");
  }
  return 0;
}

const CommandRegistration registration("info", 21, [](CLI::App& app) -> RunFunction {
  auto path = std::make_shared<std::string>();
  auto asf = std::make_shared<std::string>();
  app.description(
      "Describe a motion or array file: kind, frames, rate, duration, joints and skeleton flavour;\n"
      "for any .npz every array's name, dtype and shape (and the clip when it is AMASS layout). For motion,\n"
      "where it stands on the built-in body: lowest_sole_m and lowest_joint_m, the lowest sole and joint over\n"
      "the take above the ground plane (y = 0 in BVH, z = 0 in AMASS), and first_root_horizontal_m, the first root's distance from the\n"
      "vertical axis through the origin (docs/output-frame.md).");
  app.add_option("file", *path, "File to describe (.bvh, .asf, .amc or .npz)")->required();
  app.add_option("--asf", *asf, "Skeleton for an .amc file (default: the .asf beside it)");
  return [path, asf] { return run_info(*path, *asf); };
});

}  // namespace
}  // namespace robustcap::cli
