// `robustcap body`: prints the body model (skeleton, bones, sites) and checks its kinematics.
#include <array>
#include <charconv>
#include <cstdio>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::cli {
namespace {

using body::BodyModel;
using body::kNumImus;
using body::kNumJoints;
using body::kNumLandmarks;
using body::Mat3f;
using body::Vec3f;

struct BodyOptions {
  std::string body_path;   // SMPL .npz; empty = the built-in body
  std::string betas_text;  // comma-separated shape coefficients; empty = mean shape
  std::uint64_t seed = 1;  // seed of the random pose used by the kinematics check
};

std::vector<float> parse_betas(const std::string& text) {
  std::vector<float> betas;
  std::size_t start = 0;
  int item = 1;
  while (true) {
    const std::size_t end = text.find(',', start);
    const std::string token = text.substr(start, end == std::string::npos ? std::string::npos : end - start);
    float value = 0;
    const char* first = token.data();
    const char* last = token.data() + token.size();
    const auto [ptr, ec] = std::from_chars(first, last, value);
    if (token.empty() || ec != std::errc() || ptr != last) {
      throw Error(ErrorKind::kUsage, "--betas '" + text + "': item " + std::to_string(item) + " is '" + token +
                                         "', expected a number (e.g. --betas 0.5,-1.2,0.3)");
    }
    betas.push_back(value);
    if (end == std::string::npos) break;
    start = end + 1;
    ++item;
  }
  return betas;
}

void print_vec(const Vec3f& v) { std::printf("(%8.4f, %8.4f, %8.4f)", v.x(), v.y(), v.z()); }

void print_site(const char* name, const body::Site& site) {
  std::printf("  %-18s", name);
  if (site.vertex >= 0) {
    std::printf(" vertex %4d  rest ", site.vertex);
    print_vec(site.rest_position);
    std::printf("  weights:");
    for (const auto& [joint, w] : site.weights) std::printf(" %s %.3f", std::string(body::joint_name(joint)).c_str(), w);
  } else {
    std::printf(" joint %-15s offset ", std::string(body::joint_name(site.joint)).c_str());
    print_vec(site.rest_offset);
    std::printf("  rest ");
    print_vec(site.rest_position);
  }
  std::printf("\n");
}

// One check line; returns whether it passed.
bool report(const char* what, float error, float tolerance) {
  const bool pass = error <= tolerance;
  std::printf("  %-52s max error %.3g (tolerance %.0e)  %s\n", what, error, tolerance, pass ? "PASS" : "FAIL");
  return pass;
}

int run_body(const BodyOptions& options) {
  if (!options.betas_text.empty() && options.body_path.empty()) {
    throw Error(ErrorKind::kUsage, "--betas needs --body: the built-in body has no shape space");
  }
  const std::vector<float> betas = options.betas_text.empty() ? std::vector<float>{} : parse_betas(options.betas_text);
  const BodyModel model =
      options.body_path.empty() ? BodyModel::default_body() : BodyModel::load_smpl_npz(options.body_path, betas);

  std::printf("body: %s (%s)\n", model.name().c_str(),
              model.has_mesh() ? (std::to_string(model.rest_vertices().size()) + " vertices, " +
                                  std::to_string(model.faces().size()) + " faces")
                                     .c_str()
                               : "built-in skeleton, no mesh");
  if (!betas.empty()) {
    std::printf("betas:");
    for (float b : betas) std::printf(" %g", b);
    std::printf("\n");
  }
  std::printf("pelvis offset (SMPL J_0, trans -> root): ");
  print_vec(model.pelvis_offset());
  std::printf("\n\nskeleton (root-relative rest joints, metres; Y up, +X left, +Z forward)\n");
  std::printf("  %2s %-15s %-15s %-32s %s\n", "#", "joint", "parent", "rest position", "bone length");
  for (int i = 0; i < kNumJoints; ++i) {
    const int parent = body::kParents[i];
    std::printf("  %2d %-15s %-15s ", i, std::string(body::joint_name(i)).c_str(),
                parent < 0 ? "-" : std::string(body::joint_name(parent)).c_str());
    print_vec(model.rest_joints()[i]);
    std::printf("   %.4f\n", model.bones()[i].norm());
  }
  std::printf("\nheight (head joint above the lower foot joint): %.4f m\n", model.height());
  std::printf("leg length (hip-knee-ankle-foot bones, mean of both legs): %.4f m\n", model.leg_length());

  std::printf("\nIMU sites (orientation joint in brackets)\n");
  for (int i = 0; i < kNumImus; ++i) {
    const std::string name = std::string(body::imu_name(i)) + " [" + std::string(body::joint_name(body::kImuJoint[i])) + "]";
    print_site(name.c_str(), model.imu_sites()[i]);
  }
  std::printf("\nlandmark sites (MediaPipe Pose; * = replaced by the joint in sync_mp3d)\n");
  for (int i = 0; i < kNumLandmarks; ++i) {
    const int override_joint = body::kLandmarkJointOverride[i];
    const std::string name = std::to_string(i) + " " + std::string(body::landmark_name(i)) + (override_joint >= 0 ? "*" : "");
    print_site(name.c_str(), model.landmark_sites()[i]);
  }

  std::printf("\nkinematics check (seed %llu)\n", static_cast<unsigned long long>(options.seed));
  bool all_pass = true;
  std::array<Mat3f, kNumJoints> local, global, local_back;
  std::array<Vec3f, kNumJoints> joints, bone_joints;

  local.fill(Mat3f::Identity());
  body::forward_kinematics(model, local, Vec3f::Zero(), global, joints);
  float zero_error = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    zero_error = std::max(zero_error, (joints[i] - model.rest_joints()[i]).cwiseAbs().maxCoeff());
  }
  all_pass &= report("zero pose reproduces the rest joints", zero_error, 1e-6f);

  std::mt19937_64 rng(options.seed);
  for (auto& R : local) R = math::random_rotation<float>({-180, 180}, {-90, 90}, {-180, 180}, rng);
  const Vec3f root(0.4f, 0.9f, 2.5f);
  body::forward_kinematics(model, local, root, global, joints);
  body::inverse_kinematics_rotations(global, local_back);
  body::bone_forward_kinematics(model, global, bone_joints);
  float ik_error = 0, bone_error = 0, bone_fk_error = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    ik_error = std::max(ik_error, (local_back[i] - local[i]).cwiseAbs().maxCoeff());
    bone_fk_error = std::max(bone_fk_error, (bone_joints[i] - (joints[i] - root)).cwiseAbs().maxCoeff());
    if (i > 0) {
      const float posed = (joints[i] - joints[body::kParents[i]]).norm();
      bone_error = std::max(bone_error, std::abs(posed - model.bones()[i].norm()));
    }
  }
  all_pass &= report("random pose: IK(FK(pose)) returns the pose", ik_error, 1e-5f);
  all_pass &= report("random pose: bone lengths preserved", bone_error, 1e-5f);
  all_pass &= report("random pose: bone FK = root-relative full FK", bone_fk_error, 1e-5f);

  if (model.has_mesh()) {
    // A rigid root motion must move every skinned vertex rigidly (weights summing to 1).
    std::array<Mat3f, kNumJoints> rigid;
    rigid.fill(Mat3f::Identity());
    rigid[0] = local[0];
    body::forward_kinematics(model, rigid, root, global, joints);
    std::vector<Vec3f> vertices(model.rest_vertices().size());
    body::skin_vertices(model, global, joints, vertices);
    float rigid_error = 0;
    for (std::size_t v = 0; v < vertices.size(); ++v) {
      rigid_error = std::max(rigid_error, (vertices[v] - (rigid[0] * model.rest_vertices()[v] + root)).cwiseAbs().maxCoeff());
    }
    all_pass &= report("rigid root motion moves the mesh rigidly", rigid_error, 1e-4f);
  }
  std::printf("\n%s\n", all_pass ? "PASS" : "FAIL");
  return all_pass ? 0 : 1;
}

const CommandRegistration kBodyCommand{"body", 10, [](CLI::App& app) -> RunFunction {
  auto options = std::make_shared<BodyOptions>();
  app.description(
      "Print the body model (24-joint skeleton with parents and root-relative rest positions, bone\n"
      "lengths, height, the 6 IMU sites and 33 landmark sites) and check its kinematics: the zero\n"
      "pose reproduces the rest joints, IK after FK of a random pose returns it, bone lengths are\n"
      "preserved (and, with a mesh, a rigid root motion moves every vertex rigidly). Prints PASS or\n"
      "FAIL; exit code 0 on PASS, 1 on FAIL, 2 on bad input.");
  app.add_option("--body", options->body_path,
                 "SMPL model converted to .npz (keys v_template, f, J_regressor, weights, shapedirs,\n"
                 "kintree_table, optional J, posedirs; see docs). Default: the built-in mean-shape\n"
                 "skeleton (no mesh, sites from docs/body-sites.md)")
      ->check(CLI::ExistingFile);
  app.add_option("--betas", options->betas_text,
                 "Comma-separated SMPL shape coefficients b0,b1,... (at most the model's shape\n"
                 "components; needs --body). Default: the mean shape, using the file's J")
      ->type_name("LIST");
  app.add_option("--seed", options->seed, "Seed of the random pose used by the kinematics check")
      ->capture_default_str();
  return [options] { return run_body(*options); };
}};

}  // namespace
}  // namespace robustcap::cli
