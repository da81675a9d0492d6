// The authors' evaluation protocol over their preprocessed test sets (spec §9.1-9.2), online pass.
#include "robustcap/eval/dataset.h"

#include <cmath>
#include <fstream>

#include "robustcap/base/error.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::eval {
namespace {

namespace fs = std::filesystem;

struct Reader {
  std::string source;
  const io::PyDict* dict = nullptr;

  const io::PyList* list(std::string_view key, bool required) const {
    for (const auto& [k, v] : dict->items) {
      const std::string* ks = k ? k->as_string() : nullptr;
      if (ks && *ks == key) {
        const io::PyList* l = v->as_list();
        if (!l) {
          if (const io::PyTuple* t = v->as_tuple()) return &t->items;
          throw Error(ErrorKind::kFormat, source + ": '" + std::string(key) + "' is not a list, expected a list with one "
                                                   "entry per (sequence, view)");
        }
        return l;
      }
    }
    if (required) throw Error(ErrorKind::kMissing, source + ": no key '" + std::string(key) + "' (see docs/evaluation.md)");
    return nullptr;
  }

  const io::TorchTensor& tensor(const io::PyList& l, std::string_view key, std::size_t i) const {
    const io::TorchTensor* t = i < l.size() && l[i] ? l[i]->as_tensor() : nullptr;
    if (!t) throw Error(ErrorKind::kFormat, source + ": " + std::string(key) + "[" + std::to_string(i) + "] is not a tensor");
    return *t;
  }
};

std::string shape_text(const std::vector<std::int64_t>& s) { return shape_string(s); }

bool shape_is(const std::vector<std::int64_t>& s, std::initializer_list<std::int64_t> expected) {
  if (s.size() != expected.size()) return false;
  std::size_t i = 0;
  for (auto e : expected) {
    if (e >= 0 && s[i] != e) return false;
    ++i;
  }
  return true;
}

[[noreturn]] void bad_shape(const std::string& src, std::string_view key, std::size_t i, const std::vector<std::int64_t>& got,
                            const std::string& expected) {
  throw Error(ErrorKind::kShape, src + ": " + std::string(key) + "[" + std::to_string(i) + "] is " + shape_text(got) +
                                     ", expected " + expected);
}

std::vector<float> finite_floats(const io::TorchTensor& t, const std::string& what) {
  std::vector<float> v = t.to_f32();
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (!std::isfinite(v[k]))
      throw Error(ErrorKind::kValue, what + ": element " + std::to_string(k) + " is not finite");
  }
  return v;
}

Mat3f mat_at(const std::vector<float>& v, std::size_t offset) {
  Mat3f R;
  for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = v[offset + static_cast<std::size_t>(k)];
  return R;
}

Mat3f rodrigues(const Vec3f& a) {
  const float angle = a.norm();
  if (angle == 0.0f) return Mat3f::Identity();
  return Eigen::AngleAxisf(angle, a / angle).toRotationMatrix();
}

std::vector<std::string> read_lines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream f(path);
  if (!f) return lines;
  std::string line;
  while (std::getline(f, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) lines.push_back(line);
  }
  return lines;
}

}  // namespace

std::string_view to_string(Dataset dataset) noexcept {
  switch (dataset) {
    case Dataset::kTotalCapture: return "totalcapture";
    case Dataset::kAist: return "aist";
    case Dataset::k3dpw: return "3dpw";
    case Dataset::k3dpwOcc: return "3dpw-occ";
  }
  return "?";
}

Dataset parse_dataset_name(std::string_view name) {
  for (Dataset d : {Dataset::kTotalCapture, Dataset::kAist, Dataset::k3dpw, Dataset::k3dpwOcc}) {
    if (name == to_string(d)) return d;
  }
  throw Error(ErrorKind::kUsage, "--dataset: expected totalcapture, aist, 3dpw or 3dpw-occ, got '" + std::string(name) + "'");
}

void DatasetOptions::validate() const {
  if (max_entries < 0)
    throw Error(ErrorKind::kValue, "dataset options: max_entries is " + std::to_string(max_entries) + ", expected >= 0");
}

std::vector<TestEntry> read_test_set(const fs::path& test_pt, Dataset dataset, const std::vector<std::string>& not_aligned) {
  const io::PyObjectPtr root = io::read_torch_file(test_pt);
  Reader r{test_pt.filename().string(), root ? root->as_dict() : nullptr};
  if (!r.dict) throw Error(ErrorKind::kFormat, r.source + ": expected a dict of lists (docs/evaluation.md), got another object");
  const io::PyList& pose = *r.list("pose", true);
  const io::PyList& tran = *r.list("tran", true);
  const io::PyList& acc = *r.list("imu_acc", true);
  const io::PyList& ori = *r.list("imu_ori", true);
  const io::PyList* kp_pixels = r.list("kp2d", false);
  const io::PyList* kp_normalised = r.list("joint2d_mp", false);
  if (!kp_pixels && !kp_normalised)
    throw Error(ErrorKind::kMissing, r.source + ": no key 'kp2d' (pixels) or 'joint2d_mp' (MediaPipe-normalised)");
  const io::PyList& kp = kp_pixels ? *kp_pixels : *kp_normalised;
  const io::PyList& cam_k = *r.list("cam_K", true);
  const io::PyList& cam_t = *r.list("cam_T", true);
  const io::PyList* names = r.list("name", false);
  const io::PyList* seq_index = r.list("seq_index", false);

  const std::size_t n = pose.size();
  auto check_len = [&](const io::PyList* l, std::string_view key) {
    if (l && l->size() != n)
      throw Error(ErrorKind::kShape, r.source + ": '" + std::string(key) + "' has " + std::to_string(l->size()) +
                                         " entries, 'pose' has " + std::to_string(n) + ": expected equal");
  };
  check_len(&tran, "tran");
  check_len(&acc, "imu_acc");
  check_len(&ori, "imu_ori");
  check_len(&kp, kp_pixels ? "kp2d" : "joint2d_mp");
  check_len(&cam_k, "cam_K");
  check_len(&cam_t, "cam_T");
  check_len(names, "name");
  check_len(seq_index, "seq_index");

  std::vector<TestEntry> entries(n);
  for (std::size_t i = 0; i < n; ++i) {
    TestEntry& e = entries[i];
    const std::string tag = r.source + ": entry " + std::to_string(i);
    const io::TorchTensor& p = r.tensor(pose, "pose", i);
    const std::int64_t T = p.shape.empty() ? 0 : p.shape[0];
    if (T <= 0) bad_shape(r.source, "pose", i, p.shape, "[T,24,3] or [T,24,3,3] with T > 0");
    e.frames = static_cast<int>(T);
    e.name = "entry" + std::to_string(i);
    if (names && (*names)[i] && (*names)[i]->as_string()) e.name = *(*names)[i]->as_string();
    e.sequence_index = static_cast<int>(i);
    if (seq_index && (*seq_index)[i]) {
      if (const auto* v = std::get_if<std::int64_t>(&(*seq_index)[i]->value)) e.sequence_index = static_cast<int>(*v);
      else if (const auto* t = (*seq_index)[i]->as_tensor(); t && t->numel() == 1) e.sequence_index = static_cast<int>(t->to_i64()[0]);
      else throw Error(ErrorKind::kFormat, r.source + ": seq_index[" + std::to_string(i) + "] is not an integer");
    }

    const auto pv = finite_floats(p, tag + " pose");
    e.pose.resize(static_cast<std::size_t>(T) * 24);
    if (shape_is(p.shape, {T, 24, 3, 3})) {
      for (std::size_t k = 0; k < e.pose.size(); ++k) e.pose[k] = mat_at(pv, k * 9);
    } else if (shape_is(p.shape, {T, 24, 3})) {
      for (std::size_t k = 0; k < e.pose.size(); ++k) e.pose[k] = rodrigues(Vec3f(pv[k * 3], pv[k * 3 + 1], pv[k * 3 + 2]));
    } else {
      bad_shape(r.source, "pose", i, p.shape, "[T,24,3] or [T,24,3,3]");
    }

    const io::TorchTensor& tr = r.tensor(tran, "tran", i);
    if (!shape_is(tr.shape, {T, 3})) bad_shape(r.source, "tran", i, tr.shape, "[" + std::to_string(T) + ",3]");
    const auto tv = finite_floats(tr, tag + " tran");
    for (std::int64_t t = 0; t < T; ++t) e.tran.emplace_back(tv[t * 3], tv[t * 3 + 1], tv[t * 3 + 2]);

    const io::TorchTensor& a = r.tensor(acc, "imu_acc", i);
    if (!shape_is(a.shape, {T, 6, 3})) bad_shape(r.source, "imu_acc", i, a.shape, "[" + std::to_string(T) + ",6,3]");
    const auto av = finite_floats(a, tag + " imu_acc");
    for (std::int64_t k = 0; k < T * 6; ++k) e.acc.emplace_back(av[k * 3], av[k * 3 + 1], av[k * 3 + 2]);

    const io::TorchTensor& o = r.tensor(ori, "imu_ori", i);
    if (!shape_is(o.shape, {T, 6, 3, 3})) bad_shape(r.source, "imu_ori", i, o.shape, "[" + std::to_string(T) + ",6,3,3]");
    const auto ov = finite_floats(o, tag + " imu_ori");
    for (std::int64_t k = 0; k < T * 6; ++k) e.ori.push_back(mat_at(ov, static_cast<std::size_t>(k) * 9));

    const io::TorchTensor& K = r.tensor(cam_k, "cam_K", i);
    if (!shape_is(K.shape, {3, 3})) bad_shape(r.source, "cam_K", i, K.shape, "[3,3]");
    const Mat3f K_inv = mat_at(finite_floats(K, tag + " cam_K"), 0).inverse();
    if (!K_inv.allFinite()) throw Error(ErrorKind::kValue, tag + ": cam_K is singular");

    const std::string kp_key = kp_pixels ? "kp2d" : "joint2d_mp";
    const io::TorchTensor& k2 = r.tensor(kp, kp_key, i);
    if (!shape_is(k2.shape, {T, 33, 3}) && !shape_is(k2.shape, {T, 33, 4}))
      bad_shape(r.source, kp_key, i, k2.shape, "[" + std::to_string(T) + ",33,3] or [T,33,4]");
    const auto kv = finite_floats(k2, tag + " " + kp_key);
    const std::int64_t channels = k2.shape[2];
    e.kp2d.resize(static_cast<std::size_t>(T) * 33 * 3);
    for (std::int64_t k = 0; k < T * 33; ++k) {
      float u = kv[k * channels], v = kv[k * channels + 1];
      // joint2d_mp: MediaPipe (x, y, z, visibility) normalised to the image; pixels first (spec §9.1).
      const float conf = kv[k * channels + channels - 1];
      if (!kp_pixels) {
        u *= kNormalisedImageWidth;
        v *= kNormalisedImageHeight;
      }
      const Vec3f z1 = K_inv * Vec3f(u, v, 1.0f);
      e.kp2d[static_cast<std::size_t>(k) * 3] = z1.x() / z1.z();
      e.kp2d[static_cast<std::size_t>(k) * 3 + 1] = z1.y() / z1.z();
      e.kp2d[static_cast<std::size_t>(k) * 3 + 2] = std::clamp(conf, 0.0f, 1.0f);
    }

    // Gravity "down" in the camera frame: R_CW (0, -1, 0) = minus the second column of R_CW.
    const io::TorchTensor& ct = r.tensor(cam_t, "cam_T", i);
    const auto cv = finite_floats(ct, tag + " cam_T");
    auto gravity_at = [&](std::size_t offset) {
      const Vec3f g(-cv[offset + 1], -cv[offset + 5], -cv[offset + 9]);
      const float norm = g.norm();
      if (std::abs(norm - 1.0f) > 0.01f)
        throw Error(ErrorKind::kValue, tag + ": cam_T rotation is not a rotation (column 1 has norm " + std::to_string(norm) + ")");
      return Vec3f(g / norm);
    };
    if (shape_is(ct.shape, {4, 4}) || shape_is(ct.shape, {3, 4})) {
      e.gravity.push_back(gravity_at(0));
    } else if (shape_is(ct.shape, {T, 4, 4}) || shape_is(ct.shape, {T, 3, 4})) {
      const std::size_t stride = static_cast<std::size_t>(ct.shape[1] * 4);
      const bool per_frame = dataset == Dataset::k3dpw || dataset == Dataset::k3dpwOcc;
      // Static cameras: the protocol sets gravity once per sequence from the first extrinsics.
      for (std::int64_t t = 0; t < (per_frame ? T : 1); ++t) e.gravity.push_back(gravity_at(static_cast<std::size_t>(t) * stride));
    } else {
      bad_shape(r.source, "cam_T", i, ct.shape, "[4,4], [3,4], [T,4,4] or [T,3,4]");
    }

    if (dataset == Dataset::kTotalCapture) {
      for (int s : kTotalCaptureExcludedSequences) e.excluded = e.excluded || e.sequence_index == s;
    } else if (dataset == Dataset::kAist) {
      for (const auto& name : not_aligned) e.excluded = e.excluded || name == e.name;
    }
  }
  return entries;
}

DatasetRun run_dataset_protocol(const fs::path& data_dir, const fs::path& weights_path, const MetricsModel& model,
                                const DatasetOptions& options) {
  options.validate();
  const fs::path test_pt = data_dir / "test.pt";
  if (!fs::exists(test_pt)) throw Error(ErrorKind::kIo, test_pt.string() + ": no such file (expected the preprocessed test set)");
  std::vector<std::string> not_aligned;
  if (options.dataset == Dataset::kAist) not_aligned = read_lines(data_dir / "not_aligned.txt");
  const std::vector<TestEntry> entries = read_test_set(test_pt, options.dataset, not_aligned);

  const bool is_3dpw = options.dataset == Dataset::k3dpw || options.dataset == Dataset::k3dpwOcc;
  const fusion::MethodWeights weights = fusion::MethodWeights::load(weights_path);
  fusion::EstimatorOptions estimator_options;
  estimator_options.use_flat_floor = !is_3dpw;  // spec §9.2: 3DPW disables the flat floor
  fusion::Estimator estimator(weights, model.body(), estimator_options);

  DatasetRun run;
  run.notes.push_back("dataset " + std::string(to_string(options.dataset)) + ": online pass only; the offline SMPLify "
                      "refinement of spec 8 is out of scope, so numbers are not the paper's final ones");
  switch (options.dataset) {
    case Dataset::kAist:
      run.notes.push_back("AIST++: first_tran = true root of frame 0; headline translation error: alignment 'none'");
      break;
    case Dataset::kTotalCapture:
      run.notes.push_back("TotalCapture: first_frame = true (root from rnn6); headline translation error: alignment 'last'");
      break;
    default:
      run.notes.push_back("3DPW: first_tran = true root of frame 0, gravity per frame, flat floor off; translation not evaluated");
  }

  fusion::SensorFrame frame;
  fusion::FrameOptions frame_options;
  fusion::Estimate estimate;
  int evaluated = 0;
  for (const TestEntry& e : entries) {
    if (e.excluded) {
      ++run.excluded;
      continue;
    }
    if (options.max_entries > 0 && evaluated >= options.max_entries) break;
    ++evaluated;
    estimator.reset();
    estimator.set_gravity(e.gravity.front());
    std::vector<Mat3f> pose(static_cast<std::size_t>(e.frames) * 24);
    std::vector<Vec3f> tran(static_cast<std::size_t>(e.frames));
    SequenceReport report;
    report.name = e.name;
    report.confidence.resize(static_cast<std::size_t>(e.frames));
    report.contact.resize(static_cast<std::size_t>(e.frames));
    for (int t = 0; t < e.frames; ++t) {
      const auto tu = static_cast<std::size_t>(t);
      for (int n = 0; n < 33; ++n)
        for (int d = 0; d < 3; ++d) frame.kp2d[n][d] = e.kp2d[(tu * 33 + static_cast<std::size_t>(n)) * 3 + static_cast<std::size_t>(d)];
      for (int i = 0; i < 6; ++i) {
        frame.acc_camera[i] = e.acc[tu * 6 + static_cast<std::size_t>(i)];
        frame.R_camera_bone[i] = e.ori[tu * 6 + static_cast<std::size_t>(i)];
      }
      if (e.gravity.size() > 1) estimator.set_gravity(e.gravity[tu]);
      frame_options.first_frame = t == 0;
      frame_options.first_tran = std::nullopt;
      if (t == 0 && options.dataset != Dataset::kTotalCapture) frame_options.first_tran = e.tran[0];
      const Status status = estimator.step(frame, frame_options, estimate);
      if (!status.ok())
        throw Error(status.kind(), e.name + ": frame " + std::to_string(t) + ": " + std::string(status.message()));
      for (int j = 0; j < 24; ++j) pose[tu * 24 + static_cast<std::size_t>(j)] = estimate.local_rotations[j];
      tran[tu] = estimate.p_camera_root;
      report.confidence[tu] = static_cast<float>(estimate.confidence);
      report.contact[tu] = {estimate.contact[0], estimate.contact[1]};
    }
    MetricsOptions metrics_options;
    metrics_options.evaluate_translation = !is_3dpw;
    const MotionView predicted{pose, tran, e.frames};
    const MotionView truth{e.pose, e.tran, e.frames};
    report.metrics = evaluate_sequence(model, predicted, truth, metrics_options, e.name + " (estimate)", e.name + " (truth)");
    report.predicted_joints = posed_joints(model.body(), predicted);
    report.true_joints = posed_joints(model.body(), truth);
    run.sequences.push_back(std::move(report));
  }
  if (run.excluded > 0) run.notes.push_back(std::to_string(run.excluded) + " entries excluded by the dataset's exclusion list");
  if (run.sequences.empty()) throw Error(ErrorKind::kValue, test_pt.string() + ": no entries left to evaluate");
  return run;
}

}  // namespace robustcap::eval
