#pragma once
// Motion files by extension: .bvh (any supported flavour, retargeted), .amc (+ its .asf),
// .npz (AMASS layout) in; .bvh (the 24-joint body) and .npz (AMASS layout) out.
#include <filesystem>
#include <string>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/io/bvh.h"
#include "robustcap/motion/motion.h"
#include "robustcap/motion/retarget.h"
#include "robustcap/motion/source_skeleton.h"

namespace robustcap::motion {

struct LoadOptions {
  LengthUnit unit = LengthUnit::kAuto;  // source length unit (BVH, ASF); kAuto guesses / uses the ASF
  bool keep_rest_frame = false;         // keep a MotionBuilder rest-pose first frame
  std::filesystem::path asf;            // skeleton for an .amc; empty = the .asf beside it (same stem, or the only one)
  double amc_fps = 120.0;               // AMC files carry no rate; CMU captures at 120 Hz
  RetargetOptions retarget;             // how source skeletons map onto the body
  void validate() const;                // throws kUsage for amc_fps <= 0
};

struct LoadReport {
  std::string kind;            // "bvh", "asf/amc", "amass"
  std::string flavour;         // skeleton flavour (retargeted files), "smpl-amass" for AMASS
  std::string unit;            // unit description (retargeted files)
  bool dropped_rest_frame = false;
  int dropped_zero_frames = 0;        // all-zero (exporter padding) frames removed
  int dropped_transient_frames = 0;   // leading rest-to-pose ramp frames removed
  std::vector<std::string> warnings;  // what was off in the file but read anyway, one line each
  RetargetReport retarget;
};

// Throws robustcap::Error for unknown extensions and everything the readers reject.
Motion load_motion(const std::filesystem::path& path, const body::BodyModel& body, const LoadOptions& options = {},
                   LoadReport* report = nullptr);
// Writes by extension (.bvh or .npz); throws kUsage for another extension.
void save_motion(const std::filesystem::path& path, const Motion& motion, const body::BodyModel& body);

// The body as a BVH: SMPL joint names, offsets = the body's bones (metres), every joint with a
// "Zrotation Xrotation Yrotation" triple (the root also Xposition Yposition Zposition first), End
// Sites continuing each leaf's bone by half its length. Joints are written depth first.
io::BvhFile body_motion_to_bvh(const Motion& motion, const body::BodyModel& body);

}  // namespace robustcap::motion
