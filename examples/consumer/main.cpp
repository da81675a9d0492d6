// Embedding the estimator: load a model and the built-in body, step one frame of a standing still
// pose seen by a camera 3 m away, print the root position (camera frame, metres).
//   consumer MODEL.safetensors
#include <cstdio>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: consumer MODEL.safetensors\n");
    return 2;
  }
  try {
    using namespace robustcap;
    const fusion::MethodWeights weights = fusion::MethodWeights::load(argv[1]);
    const body::BodyModel body = body::BodyModel::default_body();
    fusion::Estimator estimator(weights, body, fusion::EstimatorOptions::live_values());
    estimator.set_gravity(math::Vec3f(0.0f, 1.0f, 0.0f));  // a level camera: "down" is +y (OpenCV)
    fusion::SensorFrame frame;
    // Every bone upright, seen from the front: camera_R_bone turns the body's +Y up into the camera's -y.
    for (auto& R : frame.camera_R_bone) R = math::Vec3f(-1.0f, -1.0f, 1.0f).asDiagonal();
    for (int n = 0; n < body::kNumLandmarks; ++n)
      frame.kp2d[n] = {0.01f * static_cast<float>(n % 5), 0.02f * static_cast<float>(n / 5) - 0.3f, 0.0f};
    fusion::FrameOptions options;
    options.first_frame = true;
    fusion::Estimate out;
    if (const Status st = estimator.step(frame, options, out); !st) {
      std::fprintf(stderr, "consumer: %s\n", st.message().data());
      return 1;
    }
    std::printf("root %.4f %.4f %.4f m, confidence %.2f\n", out.p_camera_root.x(), out.p_camera_root.y(),
                out.p_camera_root.z(), out.confidence);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "consumer: %s\n", e.what());
    return 2;
  }
}
