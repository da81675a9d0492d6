#pragma once
// Options of the online estimator (spec §5.1). The defaults are the authors' evaluation settings,
// so a default-constructed Estimator reproduces `Net.forward_online` of the published code.
#include "robustcap/math/rotation.h"

namespace robustcap::fusion {

struct EstimatorOptions {
  // Visual confidence thresholds on the mean of the 33 landmark confidences: above conf_lo the
  // visual branch runs, at or above conf_hi vision replaces the inertial joints (spec §5.4 steps
  // 5-6); in between the two are lerped. 0 <= conf_lo < conf_hi <= 1.
  double conf_lo = 0.7;
  double conf_hi = 0.8;
  // A foot counts as in contact above this probability (foot lock, floor samples; spec §5.4
  // steps 12, 14). In (0, 1).
  double contact_threshold = 0.7;
  // Flat-floor correction of the root height (spec §5.4 step 14); the authors disable it only for
  // 3DPW, whose camera moves.
  bool use_flat_floor = true;
  // Closed-form reprojection translation step (spec §5.4 step 18); off in the published
  // configuration and in the live demo.
  bool use_reprojection = false;
  // Regulariser of the reprojection step (the original's `smooth`). > 0.
  double reprojection_smooth = 1.0;
  // Feed rnn4/rnn6 synthetic landmarks of the current estimate while vision is unusable, keeping
  // their hidden states warm (spec §5.4 step 19).
  bool use_vision_updater = true;
  // Replace rnn2's hidden state by init_net(visual joints) on the first confident frame of a
  // sequence (spec §5.4 step 10).
  bool use_imu_updater = true;
  // Live mode: synthetic landmarks recomputed only every (live_update_frequency + 1)-th frame and
  // cached in between (spec §5.4 step 17). Does not change the thresholds: use live_values() for
  // the intended live thresholds.
  bool live = false;
  // Frames between two recomputations of the synthetic landmarks in live mode (the original's
  // update_vision_freq). >= 0.
  int live_update_frequency = 30;
  // Weight of the blend toward the visual root per confident frame (the original's
  // tran_filter_num; spec §5.4 step 13). >= 0; above 1 the root snaps to the visual root.
  double translation_filter = 0.05;
  // If the visual root is farther than this from the integrated root, jump to it (metres). > 0.
  double distance_threshold_m = 10.0;
  // A foot within this distance of the estimated floor is snapped onto it (metres). >= 0.
  double height_tolerance_m = 0.15;
  // Unit gravity ("down") in the camera frame until set_gravity() is called (spec §4.4). Used
  // as given, not renormalised: the authors' default is unit only to 3 digits. Finite, with a
  // norm within 0.01 of 1.
  math::Vec3f camera_gravity{-0.0029f, 0.9980f, -0.0273f};

  // Throws robustcap::Error(kUsage) naming the first offending field and its value.
  void validate() const;

  // The intended live-demo values (spec §5.5): conf range (0.85, 0.9), translation filter 0.01,
  // live mode on. Every other field keeps its default.
  static EstimatorOptions live_values();
};

}  // namespace robustcap::fusion
