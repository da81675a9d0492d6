#include "robustcap/eval/benchmark_suite.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "robustcap/base/error.h"
#include "robustcap/eval/metrics.h"
#include "robustcap/refine/refinement.h"
#include "robustcap/synth/imu_synthesis.h"
#include "robustcap/synth/vision_failure.h"

namespace robustcap::eval {
namespace {

// FNV-1a: a seed per clip that is the same on every platform and standard library.
std::uint64_t name_hash(std::string_view text) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return h;
}

std::uint64_t run_seed(std::uint64_t seed, std::string_view clip, std::string_view condition) {
  return seed ^ name_hash(clip) ^ (name_hash(condition) * 0x9e3779b97f4a7c15ULL);
}

SuiteRun measure(const MetricsModel& model, const fusion::SequenceResult& result, const synth::SensorSequence& truth) {
  MetricsOptions metrics_options;
  metrics_options.fps = truth.fps;
  metrics_options.evaluate_translation = true;
  const int T = truth.frames;
  const MotionView predicted{result.pose, result.p_camera_root, T};
  const MotionView true_motion{truth.gt_pose, truth.gt_tran, T};
  const SequenceMetrics m = evaluate_sequence(model, predicted, true_motion, metrics_options);
  SuiteRun run;
  run.frames = T;
  run.mpjpe_mm = 1e3 * m.mpjpe_m;
  run.pa_mpjpe_mm = 1e3 * m.pa_mpjpe_m;
  run.angular_error_deg = m.angular_error_deg;
  run.root_error_cm = 1e2 * m.translation_error_m[static_cast<int>(TranslationAlignment::kNone)];
  run.jitter_km_s3 = m.jitter_km_s3;
  for (const Vec3f& p : truth.gt_tran) run.subject_distance_m += p.z() / T;
  for (int t = 0; t < T; ++t) {
    const int regime = static_cast<int>(result.regime[static_cast<std::size_t>(t)]);
    ++run.regime_frames[regime];
    run.regime_mpjpe_sum_mm[regime] += 1e3 * m.mpjpe_per_frame_m[static_cast<std::size_t>(t)];
  }
  return run;
}

// The angle of a^T b in degrees, as atan2 of its axis part and its trace part (in double): exact
// near zero, where acos of the trace of float matrices cannot resolve less than ~0.03 degrees.
double angle_between_deg(const Mat3f& a, const Mat3f& b) {
  const Eigen::Matrix3d r = a.cast<double>().transpose() * b.cast<double>();
  const Eigen::Vector3d axis(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  return std::atan2(0.5 * axis.norm(), 0.5 * (r.trace() - 1.0)) * 180.0 / M_PI;
}

}  // namespace

OutputDifference difference_between(const std::string& name, const fusion::SequenceResult& main,
                                    const fusion::SequenceResult& other) {
  OutputDifference d;
  d.name = name;
  for (std::size_t i = 0; i < main.pose.size(); ++i) {
    const double angle = angle_between_deg(main.pose[i], other.pose[i]);
    d.joint_angle_deg += angle;
    d.max_joint_angle_deg = std::max(d.max_joint_angle_deg, angle);
  }
  d.joint_angle_deg /= std::max<std::size_t>(1, main.pose.size());
  for (std::size_t t = 0; t < main.p_camera_root.size(); ++t) {
    const double cm = 1e2 * static_cast<double>((main.p_camera_root[t] - other.p_camera_root[t]).norm());
    d.root_cm += cm;
    d.max_root_cm = std::max(d.max_root_cm, cm);
  }
  d.root_cm /= std::max<std::size_t>(1, main.p_camera_root.size());
  return d;
}

namespace {

// Every condition of one clip, in the order of `conditions`.
std::vector<SuiteRun> run_clip(const fusion::MethodWeights& weights, const body::BodyModel& body,
                               const MetricsModel& model, const SuiteClip& clip, const SuiteOptions& options,
                               const std::vector<std::string>& conditions) {
  const motion::Motion& m = clip.motion;
  synth::PosedSequence posed;
  synth::pose_sequence(body, m, posed);
  const synth::Camera camera = synth::framing_camera(posed.joints, m.frame_rotations(0)[0], options.camera);
  synth::SensorSynthesisOptions synthesis = options.synthesis;
  synthesis.write_first_tran = true;  // the known first position of the protocol (spec §9.1)

  std::vector<SuiteRun> runs;
  synth::SensorSequence clean;  // the `none` sensors, for the IMU-only run
  bool have_clean = false;
  for (const std::string& condition : conditions) {
    const bool imu_only = condition == kImuOnlyCondition;
    synth::SensorSequence sensors;
    if (imu_only && have_clean) {
      sensors = clean;
    } else {
      const std::string preset = imu_only ? "none" : condition;
      std::mt19937_64 rng(run_seed(options.seed, clip.name, preset));
      const auto episodes = synth::preset_failure_episodes(preset, m.frames(), m.fps, rng);
      synth::synthesize_sensors(body, m, camera, episodes, nullptr, synthesis, rng, sensors);
      if (preset == "none") {
        clean = sensors;
        have_clean = true;
      }
    }
    fusion::SensorRecording recording = fusion::read_sensor_recording(synth::to_sensor_npz(sensors));
    recording.source = clip.name;
    if (imu_only) fusion::disable_vision(recording);
    fusion::EstimatorOptions estimator_options = options.estimator;
    estimator_options.camera_gravity = sensors.gravity;
    fusion::Estimator estimator(weights, body, estimator_options);
    fusion::SequenceResult result;
    fusion::run_sequence(estimator, recording, result);
    const refine::RefineInputs inputs = refine::inputs_of(recording, camera.K.cast<double>(), clip.name);
    const auto add_run = [&](const fusion::SequenceResult& r, const std::string& name, double refine_seconds) {
      SuiteRun run = measure(model, r, sensors);
      run.clip = clip.name;
      run.group = clip.group;
      run.condition = name;
      run.reprojection_px = refine::mean_reprojection_px(body, inputs, r, options.refine_options);
      run.refine_ms_per_frame = 1e3 * refine_seconds / std::max(1, r.frames);
      runs.push_back(std::move(run));
    };
    add_run(result, condition, 0.0);
    for (const ComparedWeights& compared : options.compare) {
      fusion::Estimator other_estimator(compared.weights, body, estimator_options);
      fusion::SequenceResult other;
      fusion::run_sequence(other_estimator, recording, other);
      runs.back().differences.push_back(difference_between(compared.name, result, other));
    }
    if (std::find(options.refine.begin(), options.refine.end(), condition) == options.refine.end()) continue;
    refine::RefineOptions refine_options = options.refine_options;
    refine_options.threads = 1;
    for (const bool original : {false, true}) {
      if (original && !options.refine_original_too) continue;
      refine_options.imu_term = original ? refine::ImuTerm::kOriginal : refine::ImuTerm::kRotationDistance;
      refine::RefineReport report;
      const fusion::SequenceResult refined = refine::refine_sequence(body, *options.prior, inputs, result, refine_options, &report);
      add_run(refined, condition + (original ? kRefineOriginalSuffix : kRefineSuffix), report.seconds);
    }
  }
  return runs;
}

double nan() { return std::numeric_limits<double>::quiet_NaN(); }

}  // namespace

void SuiteOptions::validate() const {
  for (const std::string& preset : vision) {
    if (preset != "none" && preset != "light" && preset != "heavy")
      throw Error(ErrorKind::kValue, "suite vision: expected none, light or heavy, got '" + preset + "'");
  }
  if (vision.empty() && !imu_only) throw Error(ErrorKind::kValue, "suite: expected at least one condition, got none");
  if (threads < 0) throw Error(ErrorKind::kValue, "suite threads: expected >= 0, got " + std::to_string(threads));
  for (const std::string& condition : refine) {
    const bool known = (condition == kImuOnlyCondition && imu_only) ||
                       std::find(vision.begin(), vision.end(), condition) != vision.end();
    if (!known) throw Error(ErrorKind::kValue, "suite refine: '" + condition + "' is not one of the suite's conditions");
  }
  if (!refine.empty() && !prior) throw Error(ErrorKind::kValue, "suite refine: expected a pose prior, got none");
  if (!refine.empty()) refine_options.validate();
  for (const ComparedWeights& compared : compare) {
    if (compared.name.empty()) throw Error(ErrorKind::kValue, "suite compare: expected a name for every compared weights");
  }
  camera.validate();
  synthesis.validate();
  estimator.validate();
}

SuiteResults run_suite(const fusion::MethodWeights& weights, const body::BodyModel& body,
                       std::span<const SuiteClip> clips, const SuiteOptions& options, const SuiteProgress& progress) {
  options.validate();
  SuiteResults results;
  std::vector<std::string> base;  // the online runs; each refined one follows its own
  if (options.imu_only) base.push_back(kImuOnlyCondition);
  base.insert(base.end(), options.vision.begin(), options.vision.end());
  for (const std::string& condition : base) {
    results.conditions.push_back(condition);
    if (std::find(options.refine.begin(), options.refine.end(), condition) == options.refine.end()) continue;
    results.conditions.push_back(condition + kRefineSuffix);
    if (options.refine_original_too) results.conditions.push_back(condition + kRefineOriginalSuffix);
  }
  for (const SuiteClip& clip : clips) {
    if (clip.motion.frames() < kMinSuiteFrames)
      throw Error(ErrorKind::kValue, clip.name + ": expected at least " + std::to_string(kMinSuiteFrames) +
                                         " frames at 60 fps, got " + std::to_string(clip.motion.frames()));
    if (std::abs(clip.motion.fps - fusion::kNetworkFps) > 1e-6)
      throw Error(ErrorKind::kValue, clip.name + ": expected 60 fps (resample first), got " + std::to_string(clip.motion.fps));
    if (std::find(results.groups.begin(), results.groups.end(), clip.group) == results.groups.end())
      results.groups.push_back(clip.group);
  }
  const MetricsModel model(body);
  std::vector<std::vector<SuiteRun>> per_clip(clips.size());
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex mutex;  // progress reports and the first error
  std::exception_ptr failure;
  const auto worker = [&] {
    for (std::size_t i = next++; i < clips.size(); i = next++) {
      try {
        per_clip[i] = run_clip(weights, body, model, clips[i], options, base);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!failure) failure = std::current_exception();
        next = clips.size();
        return;
      }
      const int finished = ++done;
      std::lock_guard<std::mutex> lock(mutex);
      if (progress) progress(finished, static_cast<int>(clips.size()));
    }
  };
  const unsigned hardware = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t threads = std::min<std::size_t>(options.threads > 0 ? options.threads : hardware, clips.size());
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& thread : pool) thread.join();
  if (failure) std::rethrow_exception(failure);
  for (auto& runs : per_clip) results.runs.insert(results.runs.end(), runs.begin(), runs.end());
  return results;
}

std::vector<SuiteSummary> summarize_suite(const SuiteResults& results) {
  std::vector<SuiteSummary> out;
  const auto summarize = [&](const std::string& group, const std::string& condition) {
    SuiteSummary s;
    s.group = group;
    s.condition = condition;
    std::array<double, fusion::kNumConfidenceRegimes> regime_sum{};  // sum over clips of sum_k / T
    int reprojection_clips = 0;
    for (const SuiteRun& r : results.runs) {
      if (r.group != group || r.condition != condition) continue;
      ++s.clips;
      s.frames += r.frames;
      s.mpjpe_mm += r.mpjpe_mm;
      s.pa_mpjpe_mm += r.pa_mpjpe_mm;
      s.angular_error_deg += r.angular_error_deg;
      s.root_error_cm += r.root_error_cm;
      s.jitter_km_s3 += r.jitter_km_s3;
      if (!std::isnan(r.reprojection_px)) {
        s.reprojection_px += r.reprojection_px;
        ++reprojection_clips;
      }
      for (int k = 0; k < fusion::kNumConfidenceRegimes; ++k) {
        s.regime_frames[k] += r.regime_frames[k];
        s.regime_share[k] += static_cast<double>(r.regime_frames[k]) / r.frames;
        regime_sum[k] += r.regime_mpjpe_sum_mm[k] / r.frames;
      }
    }
    if (s.clips == 0) return;
    const double n = s.clips;
    s.mpjpe_mm /= n;
    s.pa_mpjpe_mm /= n;
    s.angular_error_deg /= n;
    s.root_error_cm /= n;
    s.jitter_km_s3 /= n;
    s.reprojection_px = reprojection_clips > 0 ? s.reprojection_px / reprojection_clips : nan();
    for (int k = 0; k < fusion::kNumConfidenceRegimes; ++k) {
      s.regime_mpjpe_mm[k] = s.regime_frames[k] > 0 ? regime_sum[k] / s.regime_share[k] : nan();
      s.regime_share[k] /= n;
    }
    out.push_back(s);
  };
  for (const std::string& group : results.groups)
    for (const std::string& condition : results.conditions) summarize(group, condition);
  // The mean over groups: each group's mean counts once.
  for (const std::string& condition : results.conditions) {
    SuiteSummary mean;
    mean.group = "mean";
    mean.condition = condition;
    std::array<int, fusion::kNumConfidenceRegimes> groups_with_regime{};
    int groups = 0, groups_with_reprojection = 0;
    for (const SuiteSummary& s : out) {
      if (s.condition != condition || s.group == "mean") continue;
      ++groups;
      mean.clips += s.clips;
      mean.frames += s.frames;
      mean.mpjpe_mm += s.mpjpe_mm;
      mean.pa_mpjpe_mm += s.pa_mpjpe_mm;
      mean.angular_error_deg += s.angular_error_deg;
      mean.root_error_cm += s.root_error_cm;
      mean.jitter_km_s3 += s.jitter_km_s3;
      if (!std::isnan(s.reprojection_px)) {
        mean.reprojection_px += s.reprojection_px;
        ++groups_with_reprojection;
      }
      for (int k = 0; k < fusion::kNumConfidenceRegimes; ++k) {
        mean.regime_frames[k] += s.regime_frames[k];
        mean.regime_share[k] += s.regime_share[k];
        if (!std::isnan(s.regime_mpjpe_mm[k])) {
          mean.regime_mpjpe_mm[k] += s.regime_mpjpe_mm[k];
          ++groups_with_regime[k];
        }
      }
    }
    if (groups < 2) continue;  // one group: its table is the mean
    mean.mpjpe_mm /= groups;
    mean.pa_mpjpe_mm /= groups;
    mean.angular_error_deg /= groups;
    mean.root_error_cm /= groups;
    mean.jitter_km_s3 /= groups;
    mean.reprojection_px = groups_with_reprojection > 0 ? mean.reprojection_px / groups_with_reprojection : nan();
    for (int k = 0; k < fusion::kNumConfidenceRegimes; ++k) {
      mean.regime_mpjpe_mm[k] = groups_with_regime[k] > 0 ? mean.regime_mpjpe_mm[k] / groups_with_regime[k] : nan();
      mean.regime_share[k] /= groups;
    }
    out.push_back(mean);
  }
  return out;
}

std::vector<DifferenceSummary> summarize_differences(const SuiteResults& results) {
  std::vector<DifferenceSummary> out;
  std::vector<std::string> names;
  for (const SuiteRun& r : results.runs)
    for (const OutputDifference& d : r.differences)
      if (std::find(names.begin(), names.end(), d.name) == names.end()) names.push_back(d.name);
  for (const std::string& name : names) {
    const std::size_t first = out.size();
    for (const std::string& group : results.groups) {
      for (const std::string& condition : results.conditions) {
        DifferenceSummary s{group, condition, name};
        for (const SuiteRun& r : results.runs) {
          if (r.group != group || r.condition != condition) continue;
          for (const OutputDifference& d : r.differences) {
            if (d.name != name) continue;
            ++s.clips;
            s.joint_angle_deg += d.joint_angle_deg;
            s.root_cm += d.root_cm;
            s.worst_clip_joint_angle_deg = std::max(s.worst_clip_joint_angle_deg, d.joint_angle_deg);
            s.worst_clip_root_cm = std::max(s.worst_clip_root_cm, d.root_cm);
            s.max_joint_angle_deg = std::max(s.max_joint_angle_deg, d.max_joint_angle_deg);
            s.max_root_cm = std::max(s.max_root_cm, d.max_root_cm);
          }
        }
        if (s.clips == 0) continue;
        s.joint_angle_deg /= s.clips;
        s.root_cm /= s.clips;
        out.push_back(s);
      }
    }
    if (results.groups.size() < 2) continue;
    for (const std::string& condition : results.conditions) {
      DifferenceSummary mean{"mean", condition, name};
      int groups = 0;
      for (std::size_t i = first; i < out.size(); ++i) {
        const DifferenceSummary& s = out[i];
        if (s.condition != condition || s.group == "mean") continue;
        ++groups;
        mean.clips += s.clips;
        mean.joint_angle_deg += s.joint_angle_deg;
        mean.root_cm += s.root_cm;
        mean.worst_clip_joint_angle_deg = std::max(mean.worst_clip_joint_angle_deg, s.worst_clip_joint_angle_deg);
        mean.worst_clip_root_cm = std::max(mean.worst_clip_root_cm, s.worst_clip_root_cm);
        mean.max_joint_angle_deg = std::max(mean.max_joint_angle_deg, s.max_joint_angle_deg);
        mean.max_root_cm = std::max(mean.max_root_cm, s.max_root_cm);
      }
      if (groups == 0) continue;
      mean.joint_angle_deg /= groups;
      mean.root_cm /= groups;
      out.push_back(mean);
    }
  }
  return out;
}

std::string format_difference_tables(std::span<const DifferenceSummary> summary, bool markdown) {
  std::string text;
  char line[512];
  std::vector<std::string> titles;  // "<name> against the main weights" per name, in order
  for (const DifferenceSummary& s : summary)
    if (std::find(titles.begin(), titles.end(), s.name) == titles.end()) titles.push_back(s.name);
  for (const std::string& name : titles) {
    const std::string title = name + " against the main weights (same sensors; mean over clips, worst clip, worst frame)";
    text += (text.empty() ? "" : "\n") + (markdown ? "**" + title + "**\n" : title + "\n");
    if (markdown) {
      text += "\n| group | condition | clips | joint angle deg | worst clip | worst joint-frame | root cm | worst clip | "
              "worst frame |\n|---|---|---|---|---|---|---|---|---|\n";
    } else {
      std::snprintf(line, sizeof line, "%-16s %-10s %6s %11s %11s %11s %9s %11s %11s\n", "group", "condition", "clips",
                    "angle deg", "worst clip", "worst frame", "root cm", "worst clip", "worst frame");
      text += line;
    }
    for (const DifferenceSummary& s : summary) {
      if (s.name != name) continue;
      if (markdown) {
        std::snprintf(line, sizeof line, "| %s | %s | %d | %.3f | %.3f | %.2f | %.3f | %.3f | %.2f |\n", s.group.c_str(),
                      s.condition.c_str(), s.clips, s.joint_angle_deg, s.worst_clip_joint_angle_deg, s.max_joint_angle_deg,
                      s.root_cm, s.worst_clip_root_cm, s.max_root_cm);
      } else {
        std::snprintf(line, sizeof line, "%-16s %-10s %6d %11.3f %11.3f %11.2f %9.3f %11.3f %11.2f\n", s.group.c_str(),
                      s.condition.c_str(), s.clips, s.joint_angle_deg, s.worst_clip_joint_angle_deg, s.max_joint_angle_deg,
                      s.root_cm, s.worst_clip_root_cm, s.max_root_cm);
      }
      text += line;
    }
  }
  return text;
}

std::string format_suite_tables(std::span<const SuiteSummary> summary, bool markdown) {
  std::string text;
  char line[512];
  std::vector<std::string> groups;
  for (const SuiteSummary& s : summary)
    if (std::find(groups.begin(), groups.end(), s.group) == groups.end()) groups.push_back(s.group);
  const auto regime_cell = [](const SuiteSummary& s, fusion::ConfidenceRegime regime) {
    const int k = static_cast<int>(regime);
    char cell[48];
    if (std::isnan(s.regime_mpjpe_mm[k])) {
      std::snprintf(cell, sizeof cell, "- (0%%)");
    } else {
      std::snprintf(cell, sizeof cell, "%.1f (%.0f%%)", s.regime_mpjpe_mm[k], 100.0 * s.regime_share[k]);
    }
    return std::string(cell);
  };
  for (const std::string& group : groups) {
    int clips = 0;
    for (const SuiteSummary& s : summary)
      if (s.group == group) clips = s.clips;
    const std::string title = group == "mean" ? "mean over the groups" : group + " (" + std::to_string(clips) + " clips)";
    text += (text.empty() ? "" : "\n") + (markdown ? "**" + title + "**\n" : title + "\n");
    if (markdown) {
      text += "\n| condition | MPJPE mm | PA-MPJPE mm | ang. err. deg | root err. cm | jitter km/s³ | reproj. px | "
              "high: MPJPE mm (share) | lerp | low |\n|---|---|---|---|---|---|---|---|---|---|\n";
    } else {
      std::snprintf(line, sizeof line, "%-22s %8s %9s %8s %9s %9s %8s   %-16s %-16s %-16s\n", "condition", "MPJPE", "PA-MPJPE",
                    "AngErr", "RootErr", "Jitter", "Reproj", "high MPJPE", "lerp MPJPE", "low MPJPE");
      text += line;
      std::snprintf(line, sizeof line, "%-22s %8s %9s %8s %9s %9s %8s   %-16s %-16s %-16s\n", "", "mm", "mm", "deg", "cm",
                    "km/s^3", "px", "mm (share)", "mm (share)", "mm (share)");
      text += line;
    }
    for (const SuiteSummary& s : summary) {
      if (s.group != group) continue;
      const std::string high = regime_cell(s, fusion::ConfidenceRegime::kHigh);
      const std::string lerp = regime_cell(s, fusion::ConfidenceRegime::kLerp);
      const std::string low = regime_cell(s, fusion::ConfidenceRegime::kLow);
      char reprojection[32];
      if (std::isnan(s.reprojection_px)) {
        std::snprintf(reprojection, sizeof reprojection, "-");
      } else {
        std::snprintf(reprojection, sizeof reprojection, "%.1f", s.reprojection_px);
      }
      if (markdown) {
        std::snprintf(line, sizeof line, "| %s | %.1f | %.1f | %.2f | %.1f | %.3f | %s | %s | %s | %s |\n", s.condition.c_str(),
                      s.mpjpe_mm, s.pa_mpjpe_mm, s.angular_error_deg, s.root_error_cm, s.jitter_km_s3, reprojection,
                      high.c_str(), lerp.c_str(), low.c_str());
      } else {
        std::snprintf(line, sizeof line, "%-22s %8.1f %9.1f %8.2f %9.1f %9.3f %8s   %-16s %-16s %-16s\n", s.condition.c_str(),
                      s.mpjpe_mm, s.pa_mpjpe_mm, s.angular_error_deg, s.root_error_cm, s.jitter_km_s3, reprojection,
                      high.c_str(), lerp.c_str(), low.c_str());
      }
      text += line;
    }
  }
  return text;
}

nlohmann::json suite_to_json(const SuiteResults& results, std::span<const SuiteSummary> summary) {
  const auto regimes = [](const auto& values) {
    return nlohmann::json{{"low", values[0]}, {"lerp", values[1]}, {"high", values[2]}};
  };
  const auto finite_regimes = [](const std::array<double, fusion::kNumConfidenceRegimes>& values) {
    nlohmann::json j;
    const char* names[] = {"low", "lerp", "high"};
    for (int k = 0; k < fusion::kNumConfidenceRegimes; ++k)
      j[names[k]] = std::isnan(values[k]) ? nlohmann::json(nullptr) : nlohmann::json(values[k]);
    return j;
  };
  nlohmann::json runs = nlohmann::json::array();
  for (const SuiteRun& r : results.runs) {
    std::array<double, fusion::kNumConfidenceRegimes> mean{};
    for (int k = 0; k < fusion::kNumConfidenceRegimes; ++k)
      mean[k] = r.regime_frames[k] > 0 ? r.regime_mpjpe_sum_mm[k] / r.regime_frames[k] : nan();
    runs.push_back({{"clip", r.clip},
                    {"group", r.group},
                    {"condition", r.condition},
                    {"frames", r.frames},
                    {"mpjpe_mm", r.mpjpe_mm},
                    {"pa_mpjpe_mm", r.pa_mpjpe_mm},
                    {"angular_error_deg", r.angular_error_deg},
                    {"root_error_cm", r.root_error_cm},
                    {"jitter_km_s3", r.jitter_km_s3},
                    {"subject_distance_m", r.subject_distance_m},
                    {"reprojection_px", std::isnan(r.reprojection_px) ? nlohmann::json(nullptr) : nlohmann::json(r.reprojection_px)},
                    {"refine_ms_per_frame", r.refine_ms_per_frame},
                    {"regime_frames", regimes(r.regime_frames)},
                    {"regime_mpjpe_mm", finite_regimes(mean)}});
    if (!r.differences.empty()) {
      nlohmann::json differences = nlohmann::json::array();
      for (const OutputDifference& d : r.differences)
        differences.push_back({{"name", d.name},
                               {"joint_angle_deg", d.joint_angle_deg},
                               {"max_joint_angle_deg", d.max_joint_angle_deg},
                               {"root_cm", d.root_cm},
                               {"max_root_cm", d.max_root_cm}});
      runs.back()["differences"] = std::move(differences);
    }
  }
  nlohmann::json rows = nlohmann::json::array();
  for (const SuiteSummary& s : summary) {
    rows.push_back({{"group", s.group},
                    {"condition", s.condition},
                    {"clips", s.clips},
                    {"frames", s.frames},
                    {"mpjpe_mm", s.mpjpe_mm},
                    {"pa_mpjpe_mm", s.pa_mpjpe_mm},
                    {"angular_error_deg", s.angular_error_deg},
                    {"root_error_cm", s.root_error_cm},
                    {"jitter_km_s3", s.jitter_km_s3},
                    {"reprojection_px", std::isnan(s.reprojection_px) ? nlohmann::json(nullptr) : nlohmann::json(s.reprojection_px)},
                    {"regime_frames", regimes(s.regime_frames)},
                    {"regime_share", regimes(s.regime_share)},
                    {"regime_mpjpe_mm", finite_regimes(s.regime_mpjpe_mm)}});
  }
  nlohmann::json out = {{"groups", results.groups}, {"conditions", results.conditions}, {"summary", rows}, {"runs", runs}};
  const std::vector<DifferenceSummary> differences = summarize_differences(results);
  if (!differences.empty()) {
    nlohmann::json diff_rows = nlohmann::json::array();
    for (const DifferenceSummary& s : differences)
      diff_rows.push_back({{"group", s.group},
                           {"condition", s.condition},
                           {"name", s.name},
                           {"clips", s.clips},
                           {"joint_angle_deg", s.joint_angle_deg},
                           {"worst_clip_joint_angle_deg", s.worst_clip_joint_angle_deg},
                           {"max_joint_angle_deg", s.max_joint_angle_deg},
                           {"root_cm", s.root_cm},
                           {"worst_clip_root_cm", s.worst_clip_root_cm},
                           {"max_root_cm", s.max_root_cm}});
    out["differences"] = std::move(diff_rows);
  }
  return out;
}

}  // namespace robustcap::eval
