#pragma once
// The method's 2D keypoint normalisation (spec §2 get_bbox_scale, §4.3 step 3), shared by the
// estimator (rnn4's input) and the training-data synthesis, so both feed the network the same way.
//
// Keypoints are N landmarks flattened as (x, y, confidence): x, y on the z = 1 plane.
#include <span>

namespace robustcap::body {

// max(max x - min x, max y - min y) over all landmarks, regardless of confidence.
float keypoint_bbox_scale(std::span<const float> xyc) noexcept;

// out = x, y divided by the bbox scale; every landmark except 23 (left hip) then made relative to
// landmark 23, which keeps its own scaled position (the global position cue); confidence copied.
// Returns false when the bbox is degenerate (scale 0 or not finite) and then normalises with scale 1.
// `out` may alias `xyc`; both hold 3 * kNumLandmarks floats.
bool normalize_keypoints(std::span<const float> xyc, std::span<float> out) noexcept;

}  // namespace robustcap::body
