#pragma once
// AMASS-layout .npz motions (spec §6.3): `poses` [T,156] (SMPL-H) or [T,72] (SMPL) axis-angle,
// `trans` [T,3], `betas`, `gender`, `mocap_framerate` or `mocap_frame_rate`. AMASS is Z-up.
//
// Reading: joint 23 := SMPL-H joint 37 (first right-hand joint) for 156-wide poses; Z-up -> Y-up
// with R_fix = [[1,0,0],[0,0,1],[0,-1,0]] applied to the root orientation and to the pelvis. SMPL's
// `trans` moves the model, whose pelvis sits at J_0(betas) before translation and is not moved by
// the root rotation (it rotates about the pelvis), so the Y-up root joint position is
//     root = R_fix * (trans + J_0),  J_0 = body.pelvis_offset().
// (The authors' code uses trans directly; robustcap keeps the pelvis where SMPL puts it.) Writing is
// the exact inverse: trans = R_fix^T * root - J_0, root orientation R_fix^T * L_0.
#include <filesystem>

#include "robustcap/body/body_model.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion.h"

namespace robustcap::motion {

// R_fix: AMASS Z-up world -> robustcap Y-up world.
Mat3f amass_z_up_to_y_up() noexcept;

Motion motion_from_amass(const io::NpzFile& npz, const body::BodyModel& body);
Motion read_amass(const std::filesystem::path& path, const body::BodyModel& body);
// poses [T,72] axis-angle f4, trans [T,3] f4, betas [10] f4 (zeros when the motion has none),
// gender <U, mocap_framerate f8.
io::NpzFile motion_to_amass(const Motion& motion, const body::BodyModel& body);
void write_amass(const std::filesystem::path& path, const Motion& motion, const body::BodyModel& body);
// True when the archive has `poses` and `trans` (the AMASS layout).
bool is_amass_layout(const io::NpzFile& npz) noexcept;

}  // namespace robustcap::motion
