#pragma once
// Raw Acclaim ASF skeletons and AMC motions (the CMU mocap database's native format). No body
// knowledge: bones, axes, degrees of freedom and per-frame values as the files hold them; angles
// are converted to radians on read (`:units angle deg|rad`, AMC `:DEGREES`/`:RADIANS`), lengths
// stay in the file's unit (`:units length`).
//
// Comment lines ('#') are skipped anywhere. Errors name the file and line: "01.asf:27: unknown
// keyword 'lenght' in bone 'lfemur'".
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "robustcap/math/rotation.h"

namespace robustcap::io {

// One degree of freedom of a bone or the root (ASF `dof` / `:root order` entries).
enum class AsfDof : std::uint8_t { kTx, kTy, kTz, kRx, kRy, kRz, kLength };
std::string_view to_string(AsfDof dof) noexcept;  // "tx", ..., "l"

struct AsfBone {
  int id = 0;
  std::string name;
  int parent = -1;  // index into AsfSkeleton::bones, -1 = attached to the root
  Eigen::Vector3d direction = Eigen::Vector3d::UnitY();  // unit, world frame of the rest pose
  double length = 0;                                    // ASF length unit
  Eigen::Vector3d axis_rad = Eigen::Vector3d::Zero();   // `axis` angles about x, y, z (radians)
  // ASF axis order as written ("XYZ": rotate about x first, then y, then z, i.e. C = Rz Ry Rx).
  std::string axis_order = "XYZ";
  std::vector<AsfDof> dofs;                          // AMC value order
  std::vector<std::pair<double, double>> limits;     // one per dof (radians for rotations)
};

struct AsfSkeleton {
  std::string source;
  std::string name;
  double mass_unit = 1.0;
  double length_unit = 1.0;   // `:units length`: CMU's 0.45 means 1 unit = 1/0.45 inch
  bool angles_in_degrees = true;
  std::vector<AsfDof> root_order = {AsfDof::kTx, AsfDof::kTy, AsfDof::kTz, AsfDof::kRx, AsfDof::kRy, AsfDof::kRz};
  std::string root_axis_order = "XYZ";
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();
  Eigen::Vector3d root_orientation_rad = Eigen::Vector3d::Zero();
  std::vector<AsfBone> bones;  // sorted so that every parent comes before its children

  int find_bone(std::string_view name) const noexcept;
};

// C = R_third * R_second * R_first for the ASF order string (first letter applied first), angles
// given per axis (x, y, z) in radians.
math::Mat3d asf_rotation(const Eigen::Vector3d& xyz_rad, std::string_view order);

struct AmcMotion {
  std::string source;
  int frames = 0;
  // Per frame: root values (AsfSkeleton::root_order) then every bone's dof values in
  // AsfSkeleton::bones order; angles in radians, lengths in ASF units.
  int values_per_frame = 0;
  std::vector<int> bone_first_value;  // per bone: index of its first value within a frame
  std::vector<double> values;         // frames * values_per_frame
  std::vector<int> frame_numbers;     // the numbers written in the file (usually 1, 2, ...)

  const double* frame(int f) const noexcept { return values.data() + static_cast<std::size_t>(f) * values_per_frame; }
};

AsfSkeleton parse_asf(std::string_view text, std::string_view name);
AsfSkeleton read_asf(const std::filesystem::path& path);
// Every bone with dofs must appear exactly once per frame (in any order); bones without dofs may be
// omitted or listed with no values.
AmcMotion parse_amc(std::string_view text, std::string_view name, const AsfSkeleton& skeleton);
AmcMotion read_amc(const std::filesystem::path& path, const AsfSkeleton& skeleton);

}  // namespace robustcap::io
