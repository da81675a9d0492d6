// Readers for the authors' and robustcap's test-set layouts (include/robustcap/eval/test_set.h).
#include "robustcap/eval/test_set.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <map>
#include <optional>
#include <utility>

#include "robustcap/base/error.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::eval {

namespace fs = std::filesystem;
using Shape = std::vector<std::int64_t>;

namespace {

// The names a layout stores its per-sequence lists under. The authors' 3DPW files keep the
// camera-frame motion under their own names (preprocess_3dpw); the others share one set.
struct Keys {
  std::string_view pose, tran, ori, acc;
};
constexpr Keys kWorldKeys{"pose", "tran", "imu_ori", "imu_acc"};
constexpr Keys k3dpwKeys{"posec", "tranc", "imu_oric", "imu_accc"};

bool shape_is(const Shape& s, std::initializer_list<std::int64_t> expected) {
  if (s.size() != expected.size()) return false;
  std::size_t i = 0;
  for (auto e : expected) {
    if (e >= 0 && s[i] != e) return false;
    ++i;
  }
  return true;
}

std::string item(std::string_view key, std::size_t i) { return std::string(key) + "[" + std::to_string(i) + "]"; }
std::string item(std::string_view key, std::size_t i, std::size_t j) { return item(key, i) + "[" + std::to_string(j) + "]"; }

Mat3f mat_at(const std::vector<float>& v, std::size_t offset) {
  Mat3f R;
  for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = v[offset + static_cast<std::size_t>(k)];
  return R;
}

Vec3f vec_at(const std::vector<float>& v, std::size_t offset) { return {v[offset], v[offset + 1], v[offset + 2]}; }

Mat3f rodrigues(const Vec3f& a) {
  const float angle = a.norm();
  if (angle == 0.0f) return Mat3f::Identity();
  return Eigen::AngleAxisf(angle, a / angle).toRotationMatrix();
}

// The lists of the file's dict, by key, with messages naming the file.
class Lists {
 public:
  Lists(std::string source, const io::PyDict& dict) : source_(std::move(source)), dict_(&dict) {}

  const std::string& source() const noexcept { return source_; }

  // nullptr when absent. A tuple counts as a list.
  const io::PyList* find(std::string_view key) const {
    for (const auto& [k, v] : dict_->items) {
      const std::string* ks = k ? k->as_string() : nullptr;
      if (!ks || *ks != key) continue;
      if (const io::PyList* l = v ? v->as_list() : nullptr) return l;
      if (const io::PyTuple* t = v ? v->as_tuple() : nullptr) return &t->items;
      throw Error(ErrorKind::kFormat, source_ + ": '" + std::string(key) + "' is not a list, expected a list with one "
                                                "entry per sequence (docs/evaluation.md)");
    }
    return nullptr;
  }

  const io::PyList& get(std::string_view key, std::string_view layout) const {
    if (const io::PyList* l = find(key)) return *l;
    throw Error(ErrorKind::kMissing, source_ + ": no key '" + std::string(key) + "' (expected " + std::string(layout) +
                                         ", docs/evaluation.md)");
  }

  bool has(std::string_view key) const {
    for (const auto& [k, v] : dict_->items) {
      const std::string* ks = k ? k->as_string() : nullptr;
      if (ks && *ks == key) return true;
    }
    return false;
  }

  const io::TorchTensor& tensor(const io::PyList& l, std::string_view key, std::size_t i) const {
    const io::TorchTensor* t = i < l.size() && l[i] ? l[i]->as_tensor() : nullptr;
    if (!t) throw Error(ErrorKind::kFormat, source_ + ": " + item(key, i) + " is not a tensor");
    return *t;
  }

  [[noreturn]] void bad_shape(const std::string& what, const Shape& got, const std::string& expected) const {
    throw Error(ErrorKind::kShape, source_ + ": " + what + " is " + shape_string(got) + ", expected " + expected);
  }

  void check_length(const io::PyList* l, std::string_view key, std::size_t n, std::string_view reference) const {
    if (l && l->size() != n)
      throw Error(ErrorKind::kShape, source_ + ": '" + std::string(key) + "' has " + std::to_string(l->size()) +
                                         " entries, '" + std::string(reference) + "' has " + std::to_string(n) +
                                         ": expected equal");
  }

  std::string string_at(const io::PyList& l, std::string_view key, std::size_t i) const {
    const std::string* s = l[i] ? l[i]->as_string() : nullptr;
    if (!s) throw Error(ErrorKind::kFormat, source_ + ": " + item(key, i) + " is not a string");
    return *s;
  }

 private:
  std::string source_;
  const io::PyDict* dict_;
};

std::vector<float> finite_values(const io::TorchTensor& t, const std::string& what) {
  std::vector<float> v = t.to_f32();
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (!std::isfinite(v[k]))
      throw Error(ErrorKind::kValue, what + ": element " + std::to_string(k) + " is not finite, expected finite values");
  }
  return v;
}

constexpr std::string_view kPoseShapes = "[T,72], [T,24,3] (axis-angle) or [T,24,3,3]";

// Frames of a pose tensor of any accepted shape, or throws.
std::int64_t pose_frames(const Lists& lists, const io::TorchTensor& p, const std::string& what) {
  const std::int64_t T = p.shape.empty() ? 0 : p.shape[0];
  if (T <= 0 || !(shape_is(p.shape, {T, 72}) || shape_is(p.shape, {T, 24, 3}) || shape_is(p.shape, {T, 24, 3, 3})))
    lists.bad_shape(what, p.shape, std::string(kPoseShapes) + " with T > 0");
  return T;
}

std::vector<Mat3f> pose_rotations(const io::TorchTensor& p, const std::string& what) {
  const std::vector<float> v = finite_values(p, what);
  std::vector<Mat3f> out(static_cast<std::size_t>(p.shape[0]) * body::kNumJoints);
  const bool matrices = p.shape.size() == 4;
  for (std::size_t k = 0; k < out.size(); ++k) out[k] = matrices ? mat_at(v, k * 9) : rodrigues(vec_at(v, k * 3));
  return out;
}

// Gravity "down" in the camera frame: R_CW (0,-1,0), minus the second column of R_CW. The offset is
// that of a [4,4] or [3,4] block.
Vec3f gravity_at(const std::vector<float>& cam_t, std::size_t offset, const std::string& what) {
  const Vec3f g(-cam_t[offset + 1], -cam_t[offset + 5], -cam_t[offset + 9]);
  const float norm = g.norm();
  if (std::abs(norm - 1.0f) > 0.01f)
    throw Error(ErrorKind::kValue, what + ": the rotation block is not a rotation (column 1 has norm " + std::to_string(norm) +
                                       "), expected R_CW of a world-to-camera transform");
  return g / norm;
}

Mat3f inverse_intrinsics(const std::vector<float>& K, std::size_t offset, const std::string& what) {
  const Mat3f K_inv = mat_at(K, offset).inverse();
  if (!K_inv.allFinite()) throw Error(ErrorKind::kValue, what + " is singular, expected camera intrinsics");
  return K_inv;
}

// Landmarks [T,33,C] from `values` at `offset` (C >= 3: x, y, ..., confidence last) to the z = 1
// plane: normalised coordinates first times 1920 x 1080, then K^-1; the confidence as third channel.
std::vector<float> keypoints_z1(const std::vector<float>& values, std::size_t offset, std::int64_t frames,
                                std::int64_t channels, bool normalised, const Mat3f& K_inv) {
  std::vector<float> out(static_cast<std::size_t>(frames) * 33 * 3);
  const auto C = static_cast<std::size_t>(channels);
  for (std::size_t k = 0; k < static_cast<std::size_t>(frames) * 33; ++k) {
    const float* p = values.data() + offset + k * C;
    float u = p[0], v = p[1];
    if (normalised) {
      u *= kNormalisedImageWidth;
      v *= kNormalisedImageHeight;
    }
    const Vec3f z1 = K_inv * Vec3f(u, v, 1.0f);
    out[k * 3] = z1.x() / z1.z();
    out[k * 3 + 1] = z1.y() / z1.z();
    out[k * 3 + 2] = std::clamp(p[C - 1], 0.0f, 1.0f);
  }
  return out;
}

bool valid_keypoint_shape(const Shape& s, std::int64_t frames) {
  return s.size() == 3 && s[0] == frames && s[1] == 33 && s[2] >= 3;
}

std::string replace_all(std::string text, std::string_view from, std::string_view to) {
  for (std::size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size()))
    text.replace(at, from.size(), to);
  return text;
}

// View j (0-based) as the authors name it: AIST++ c01 ... (cAll in the sequence name stands for it).
std::string aist_view_name(const std::string& sequence_name, int view) {
  const std::string camera = "c0" + std::to_string(view + 1);
  if (sequence_name.find("cAll") != std::string::npos) return replace_all(sequence_name, "cAll", camera);
  return sequence_name + "_" + camera;
}

std::optional<std::int64_t> integer(const io::PyObjectPtr& o) {
  if (!o) return std::nullopt;
  if (const auto* v = std::get_if<std::int64_t>(&o->value)) return *v;
  if (const auto* t = o->as_tensor(); t && t->numel() == 1 &&
                                      t->dtype != io::TorchDType::kFloat32 && t->dtype != io::TorchDType::kFloat64 &&
                                      t->dtype != io::TorchDType::kFloat16 && t->dtype != io::TorchDType::kBFloat16)
    return t->to_i64()[0];
  return std::nullopt;
}

}  // namespace

struct TestSet::Impl {
  io::PyObjectPtr root;  // owns every object the pointers below point into
  std::string source;
  TestSetLayout layout = TestSetLayout::kAuthors;
  Dataset dataset = Dataset::kAist;
  DatasetProtocol protocol;
  bool camera_frame = false;  // the authors' 3DPW layout (and robustcap's): no per-view conversion
  Keys keys = kWorldKeys;
  const io::PyList* pose = nullptr;
  const io::PyList* tran = nullptr;
  const io::PyList* ori = nullptr;
  const io::PyList* acc = nullptr;
  const io::PyList* cam_k = nullptr;
  const io::PyList* cam_t = nullptr;
  const io::PyList* kp = nullptr;
  std::string kp_key;
  bool kp_normalised = true;
  int num_sequences = 0;
  std::vector<TestEntryInfo> entries;

  TestEntry load(std::size_t k) const;
  // View `view` of sequence i's keypoints: (tensor, offset in its values) or none (a None view).
  std::pair<const io::TorchTensor*, std::size_t> view_keypoints(std::size_t i, int view, std::int64_t frames) const;
};

namespace {

using Impl = TestSet::Impl;

// The motion and IMU tensors of sequence i, checked against each other; returns the frame count.
std::int64_t check_motion(const Impl& s, const Lists& lists, std::size_t i) {
  const io::TorchTensor& p = lists.tensor(*s.pose, s.keys.pose, i);
  const std::int64_t T = pose_frames(lists, p, item(s.keys.pose, i));
  const std::string Ts = std::to_string(T);
  const io::TorchTensor& tr = lists.tensor(*s.tran, s.keys.tran, i);
  if (!shape_is(tr.shape, {T, 3})) lists.bad_shape(item(s.keys.tran, i), tr.shape, "[" + Ts + ",3]");
  const io::TorchTensor& o = lists.tensor(*s.ori, s.keys.ori, i);
  if (!shape_is(o.shape, {T, 6, 3, 3})) lists.bad_shape(item(s.keys.ori, i), o.shape, "[" + Ts + ",6,3,3]");
  const io::TorchTensor& a = lists.tensor(*s.acc, s.keys.acc, i);
  if (!shape_is(a.shape, {T, 6, 3})) lists.bad_shape(item(s.keys.acc, i), a.shape, "[" + Ts + ",6,3]");
  for (const auto& [key, t] : {std::pair{s.keys.pose, &p}, {s.keys.tran, &tr}, {s.keys.ori, &o}, {s.keys.acc, &a}})
    finite_values(*t, lists.source() + ": " + item(key, i));
  return T;
}

// The motion, IMU and camera lists of a layout, under its key names.
void bind_lists(Impl& s, const Lists& lists, const Keys& keys, std::string_view layout) {
  s.keys = keys;
  s.pose = &lists.get(keys.pose, layout);
  s.tran = &lists.get(keys.tran, layout);
  s.ori = &lists.get(keys.ori, layout);
  s.acc = &lists.get(keys.acc, layout);
  s.cam_k = &lists.get("cam_K", layout);
  s.cam_t = &lists.get("cam_T", layout);
}

// The authors' AIST++ and TotalCapture files (preprocess_aist, preprocess_my_totalcapture): world frame,
// V views per sequence.
void read_authors_multiview(Impl& s, const Lists& lists, const std::vector<std::string>& not_aligned) {
  constexpr std::string_view kLayout = "the authors' layout";
  bind_lists(s, lists, kWorldKeys, kLayout);
  s.kp = &lists.get("joint2d_mp", kLayout);
  s.kp_key = "joint2d_mp";
  s.kp_normalised = s.protocol.normalised_keypoints;  // MediaPipe's normalised (x, y)
  const io::PyList& names = lists.get("name", kLayout);
  const io::PyList* seq_index = lists.find("seq_index");  // not theirs; honoured when present
  const std::size_t n = s.pose->size();
  for (const auto& [l, key] : {std::pair{s.tran, "tran"}, {s.ori, "imu_ori"}, {s.acc, "imu_acc"}, {s.cam_k, "cam_K"},
                               {s.cam_t, "cam_T"}, {s.kp, "joint2d_mp"}, {&names, "name"}, {seq_index, "seq_index"}})
    lists.check_length(l, key, n, "pose");
  const bool totalcapture = s.dataset == Dataset::kTotalCapture;
  if (totalcapture && !seq_index && !totalcapture_sequence_index(0, static_cast<int>(n)))
    throw Error(ErrorKind::kShape, lists.source() + ": holds " + std::to_string(n) +
                                       " TotalCapture sequences, expected the 42 the authors' preprocess.py keeps "
                                       "(2, 12, 42 dropped) or all 45, or a 'seq_index' list with each sequence's own "
                                       "index (the exclusions go by it, never by an entry's position)");
  s.num_sequences = static_cast<int>(n);

  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t T = check_motion(s, lists, i);
    const std::string name = lists.string_at(names, "name", i);
    const io::TorchTensor& K = lists.tensor(*s.cam_k, "cam_K", i);
    const std::int64_t V = K.shape.empty() ? 0 : K.shape[0];
    if (V <= 0 || !shape_is(K.shape, {V, 3, 3})) lists.bad_shape(item("cam_K", i), K.shape, "[V,3,3] with V > 0 views");
    const io::TorchTensor& Tcw = lists.tensor(*s.cam_t, "cam_T", i);
    if (!shape_is(Tcw.shape, {V, 4, 4}) && !shape_is(Tcw.shape, {V, 3, 4}))
      lists.bad_shape(item("cam_T", i), Tcw.shape,
                      "[" + std::to_string(V) + ",4,4] (one world-to-camera T_CW per view of cam_K)");
    const auto k_values = finite_values(K, lists.source() + ": " + item("cam_K", i));
    const auto t_values = finite_values(Tcw, lists.source() + ": " + item("cam_T", i));
    const std::size_t t_stride = static_cast<std::size_t>(Tcw.shape[1]) * 4;
    int sequence_index = static_cast<int>(i);
    if (seq_index) {
      const auto v = integer((*seq_index)[i]);
      if (!v) throw Error(ErrorKind::kFormat, lists.source() + ": " + item("seq_index", i) + " is not an integer");
      sequence_index = static_cast<int>(*v);
    } else if (totalcapture) {
      sequence_index = *totalcapture_sequence_index(static_cast<int>(i), static_cast<int>(n));
    }

    // joint2d_mp[i]: a list of V [T,33,C] tensors or None (AIST++), or one [V,T,33,C] tensor (TotalCapture).
    const io::PyObjectPtr& kp = (*s.kp)[i];
    const io::TorchTensor* stacked = kp ? kp->as_tensor() : nullptr;
    const io::PyList* per_view = kp ? kp->as_list() : nullptr;
    if (!per_view && kp && kp->as_tuple()) per_view = &kp->as_tuple()->items;
    if (stacked) {
      if (stacked->shape.size() != 4 || stacked->shape[0] != V || stacked->shape[1] != T || stacked->shape[2] != 33 ||
          stacked->shape[3] < 3)
        lists.bad_shape(item("joint2d_mp", i), stacked->shape,
                        "[" + std::to_string(V) + "," + std::to_string(T) + ",33,4] (views of cam_K, frames of pose) or a "
                        "list of " + std::to_string(V) + " [T,33,4]");
      finite_values(*stacked, lists.source() + ": " + item("joint2d_mp", i));
    } else if (per_view) {
      if (per_view->size() != static_cast<std::size_t>(V))
        throw Error(ErrorKind::kShape, lists.source() + ": " + item("joint2d_mp", i) + " has " +
                                           std::to_string(per_view->size()) + " views, expected " + std::to_string(V) +
                                           " (the views of cam_K)");
    } else {
      throw Error(ErrorKind::kFormat, lists.source() + ": " + item("joint2d_mp", i) +
                                          " is neither a tensor nor a list of views, expected [V,T,33,4] or V x [T,33,4]");
    }

    for (int j = 0; j < static_cast<int>(V); ++j) {
      const auto ju = static_cast<std::size_t>(j);
      const std::string what = lists.source() + ": " + item("cam_T", i, ju);
      gravity_at(t_values, ju * t_stride, what);
      inverse_intrinsics(k_values, ju * 9, lists.source() + ": " + item("cam_K", i, ju));
      TestEntryInfo info;
      info.sequence_name = name;
      info.sequence = static_cast<int>(i);
      info.sequence_index = sequence_index;
      info.view = j;
      info.frames = static_cast<int>(T);
      info.name = totalcapture ? name + "_cam" + std::to_string(j + 1) : aist_view_name(name, j);
      bool has_keypoints = stacked != nullptr;
      if (per_view) {
        const io::PyObjectPtr& o = (*per_view)[ju];
        if (o && !o->is_none()) {
          const io::TorchTensor* t = o->as_tensor();
          if (!t)
            throw Error(ErrorKind::kFormat, lists.source() + ": " + item("joint2d_mp", i, ju) + " is not a tensor or None");
          if (!valid_keypoint_shape(t->shape, T))
            lists.bad_shape(item("joint2d_mp", i, ju), t->shape, "[" + std::to_string(T) + ",33,4] (frames of pose)");
          finite_values(*t, lists.source() + ": " + item("joint2d_mp", i, ju));
          has_keypoints = true;
        }
      }
      if (totalcapture && is_totalcapture_excluded(sequence_index)) {
        info.excluded_by = "TotalCapture sequence " + std::to_string(sequence_index) + " (video and motion not aligned)";
      } else if (!has_keypoints) {
        info.excluded_by = "no keypoints (joint2d_mp is None)";
      } else if (!totalcapture && std::find(not_aligned.begin(), not_aligned.end(), info.name) != not_aligned.end()) {
        info.excluded_by = "not_aligned.txt";
      }
      s.entries.push_back(std::move(info));
    }
  }
}

// The authors' 3DPW and 3DPW-OCC files (preprocess_3dpw, preprocess_3dpwocc): one person per entry in
// the camera frame, pixel keypoints, one extrinsic per frame.
void read_authors_3dpw(Impl& s, const Lists& lists) {
  constexpr std::string_view kLayout = "the authors' 3DPW layout";
  bind_lists(s, lists, k3dpwKeys, kLayout);
  s.camera_frame = true;
  s.kp = &lists.get("joint2d_mp", kLayout);
  s.kp_key = "joint2d_mp";
  s.kp_normalised = s.protocol.normalised_keypoints;  // pixels (run_3dpw_detector maps them back to the image)
  const io::PyList& names = lists.get("name", kLayout);
  const std::size_t n = s.pose->size();
  for (const auto& [l, key] : {std::pair{s.tran, "tranc"}, {s.ori, "imu_oric"}, {s.acc, "imu_accc"}, {s.cam_k, "cam_K"},
                               {s.cam_t, "cam_T"}, {s.kp, "joint2d_mp"}, {&names, "name"}})
    lists.check_length(l, key, n, "posec");
  s.num_sequences = static_cast<int>(n);
  std::map<std::string, int> people;  // entries so far per sequence name: their detector's <name>_<person>
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t T = check_motion(s, lists, i);
    const std::string name = lists.string_at(names, "name", i);
    const io::TorchTensor& K = lists.tensor(*s.cam_k, "cam_K", i);
    if (!shape_is(K.shape, {3, 3})) lists.bad_shape(item("cam_K", i), K.shape, "[3,3]");
    inverse_intrinsics(finite_values(K, lists.source() + ": " + item("cam_K", i)), 0, lists.source() + ": " + item("cam_K", i));
    const io::TorchTensor& Tcw = lists.tensor(*s.cam_t, "cam_T", i);
    if (Tcw.shape.size() != 3 || Tcw.shape[0] < T || !(Tcw.shape[1] == 4 || Tcw.shape[1] == 3) || Tcw.shape[2] != 4)
      lists.bad_shape(item("cam_T", i), Tcw.shape, "[T,4,4] with T >= " + std::to_string(T) + " (one T_CW per frame)");
    const auto t_values = finite_values(Tcw, lists.source() + ": " + item("cam_T", i));
    const std::size_t stride = static_cast<std::size_t>(Tcw.shape[1]) * 4;
    for (std::int64_t t = 0; t < T; ++t)
      gravity_at(t_values, static_cast<std::size_t>(t) * stride,
                 lists.source() + ": " + item("cam_T", i, static_cast<std::size_t>(t)));
    TestEntryInfo info;
    info.sequence_name = name;
    info.sequence = static_cast<int>(i);
    info.sequence_index = static_cast<int>(i);
    info.frames = static_cast<int>(T);
    info.name = name + "_" + std::to_string(people[name]++);
    const io::PyObjectPtr& kp = (*s.kp)[i];
    if (!kp || kp->is_none()) {
      info.excluded_by = "no keypoints (joint2d_mp is None)";  // evaluate_pw3d_ours skips it
    } else {
      const io::TorchTensor& k2 = lists.tensor(*s.kp, "joint2d_mp", i);
      if (!valid_keypoint_shape(k2.shape, T))
        lists.bad_shape(item("joint2d_mp", i), k2.shape,
                        "[" + std::to_string(T) + ",33,3] (pixels, confidence; frames of posec)");
      finite_values(k2, lists.source() + ": " + item("joint2d_mp", i));
    }
    s.entries.push_back(std::move(info));
  }
}

// robustcap's flattened layout: one camera-frame entry per (sequence, view).
void read_robustcap(Impl& s, const Lists& lists, const std::vector<std::string>& not_aligned) {
  constexpr std::string_view kLayout = "robustcap's layout or the authors'";
  bind_lists(s, lists, kWorldKeys, kLayout);
  s.camera_frame = true;
  const io::PyList* kp_pixels = lists.find("kp2d");
  const io::PyList* kp_normalised = lists.find("joint2d_mp");
  if (!kp_pixels && !kp_normalised)
    throw Error(ErrorKind::kMissing, lists.source() + ": no key 'kp2d' (pixels) or 'joint2d_mp' (MediaPipe-normalised)");
  s.kp = kp_pixels ? kp_pixels : kp_normalised;
  s.kp_key = kp_pixels ? "kp2d" : "joint2d_mp";
  s.kp_normalised = !kp_pixels;
  const io::PyList* names = lists.find("name");
  const io::PyList* seq_index = lists.find("seq_index");
  const std::size_t n = s.pose->size();
  for (const auto& [l, key] : {std::pair{s.tran, "tran"}, {s.ori, "imu_ori"}, {s.acc, "imu_acc"}, {s.cam_k, "cam_K"},
                               {s.cam_t, "cam_T"}, {s.kp, s.kp_key.c_str()}, {names, "name"}, {seq_index, "seq_index"}})
    lists.check_length(l, key, n, "pose");
  const bool totalcapture = s.dataset == Dataset::kTotalCapture;
  if (totalcapture && !seq_index)
    throw Error(ErrorKind::kMissing, lists.source() + ": no key 'seq_index', expected each (sequence, view) entry's "
                                         "sequence index (TotalCapture excludes sequences 2, 12, 42 by it)");
  s.num_sequences = static_cast<int>(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t T = check_motion(s, lists, i);
    const io::TorchTensor& K = lists.tensor(*s.cam_k, "cam_K", i);
    if (!shape_is(K.shape, {3, 3}))
      lists.bad_shape(item("cam_K", i), K.shape, "[3,3] (robustcap's layout) or [V,3,3] (the authors')");
    inverse_intrinsics(finite_values(K, lists.source() + ": " + item("cam_K", i)), 0, lists.source() + ": " + item("cam_K", i));
    const io::TorchTensor& k2 = lists.tensor(*s.kp, s.kp_key, i);
    if (!shape_is(k2.shape, {T, 33, 3}) && !shape_is(k2.shape, {T, 33, 4}))
      lists.bad_shape(item(s.kp_key, i), k2.shape, "[" + std::to_string(T) + ",33,3] or [T,33,4]");
    finite_values(k2, lists.source() + ": " + item(s.kp_key, i));
    const io::TorchTensor& Tcw = lists.tensor(*s.cam_t, "cam_T", i);
    if (!shape_is(Tcw.shape, {4, 4}) && !shape_is(Tcw.shape, {3, 4}) && !shape_is(Tcw.shape, {T, 4, 4}) &&
        !shape_is(Tcw.shape, {T, 3, 4}))
      lists.bad_shape(item("cam_T", i), Tcw.shape, "[4,4], [3,4], [T,4,4] or [T,3,4]");
    const auto t_values = finite_values(Tcw, lists.source() + ": " + item("cam_T", i));
    gravity_at(t_values, 0, lists.source() + ": " + item("cam_T", i));

    TestEntryInfo info;
    info.name = "entry" + std::to_string(i);
    if (names && (*names)[i] && (*names)[i]->as_string()) info.name = *(*names)[i]->as_string();
    info.sequence_name = info.name;
    info.sequence = static_cast<int>(i);
    info.sequence_index = static_cast<int>(i);
    if (seq_index) {
      const auto v = integer((*seq_index)[i]);
      if (!v) throw Error(ErrorKind::kFormat, lists.source() + ": " + item("seq_index", i) + " is not an integer");
      info.sequence_index = static_cast<int>(*v);
    }
    info.frames = static_cast<int>(T);
    if (totalcapture && is_totalcapture_excluded(info.sequence_index)) {
      info.excluded_by = "TotalCapture sequence " + std::to_string(info.sequence_index) + " (video and motion not aligned)";
    } else if (s.dataset == Dataset::kAist &&
               std::find(not_aligned.begin(), not_aligned.end(), info.name) != not_aligned.end()) {
      info.excluded_by = "not_aligned.txt";
    }
    s.entries.push_back(std::move(info));
  }
}

}  // namespace

std::pair<const io::TorchTensor*, std::size_t> TestSet::Impl::view_keypoints(std::size_t i, int view,
                                                                             std::int64_t frames) const {
  const io::PyObjectPtr& kp_object = (*kp)[i];
  if (!kp_object || kp_object->is_none()) return {nullptr, 0};
  if (const io::TorchTensor* t = kp_object->as_tensor()) {
    if (view < 0 || t->shape.size() == 3) return {t, 0};
    const auto channels = static_cast<std::size_t>(t->shape[3]);
    return {t, static_cast<std::size_t>(view) * static_cast<std::size_t>(frames) * 33 * channels};
  }
  const io::PyList* views = kp_object->as_list();
  if (!views && kp_object->as_tuple()) views = &kp_object->as_tuple()->items;
  const io::PyObjectPtr& o = (*views)[static_cast<std::size_t>(view)];
  if (!o || o->is_none()) return {nullptr, 0};
  return {o->as_tensor(), 0};
}

TestEntry TestSet::Impl::load(std::size_t k) const {
  assert(k < entries.size());
  TestEntry e;
  e.info = entries[k];
  const auto i = static_cast<std::size_t>(e.info.sequence);
  const std::int64_t T = e.info.frames;
  const auto Tu = static_cast<std::size_t>(T);
  const std::string tag = source + ": " + e.info.name;

  // The view's world-to-camera transform (identity for camera-frame layouts) and intrinsics.
  Mat3f R_cw = Mat3f::Identity();
  Vec3f t_cw = Vec3f::Zero();
  const io::TorchTensor& K = *(*cam_k)[i]->as_tensor();
  const io::TorchTensor& Tcw = *(*cam_t)[i]->as_tensor();
  const auto k_values = K.to_f32();
  const auto t_values = Tcw.to_f32();
  const std::size_t view = e.info.view >= 0 ? static_cast<std::size_t>(e.info.view) : 0;
  const std::size_t t_block = static_cast<std::size_t>(Tcw.shape[Tcw.shape.size() - 2]) * 4;
  const Mat3f K_inv = inverse_intrinsics(k_values, K.shape.size() == 3 ? view * 9 : 0, tag + ": cam_K");
  if (!camera_frame) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) R_cw(r, c) = t_values[view * t_block + static_cast<std::size_t>(r * 4 + c)];
      t_cw[r] = t_values[view * t_block + static_cast<std::size_t>(r * 4 + 3)];
    }
  }

  e.pose = pose_rotations(*(*pose)[i]->as_tensor(), tag + ": " + std::string(keys.pose));
  const auto tv = (*tran)[i]->as_tensor()->to_f32();
  const auto ov = (*ori)[i]->as_tensor()->to_f32();
  const auto av = (*acc)[i]->as_tensor()->to_f32();
  e.tran.resize(Tu);
  e.ori.resize(Tu * 6);
  e.acc.resize(Tu * 6);
  for (std::size_t t = 0; t < Tu; ++t) {
    e.pose[t * body::kNumJoints] = R_cw * e.pose[t * body::kNumJoints];
    e.tran[t] = R_cw * vec_at(tv, t * 3) + t_cw;
    for (std::size_t s = 0; s < 6; ++s) {
      e.ori[t * 6 + s] = R_cw * mat_at(ov, (t * 6 + s) * 9);
      e.acc[t * 6 + s] = R_cw * vec_at(av, (t * 6 + s) * 3);
    }
  }

  const auto [kp_tensor, kp_offset] = view_keypoints(i, e.info.view, T);
  assert(kp_tensor);
  e.kp2d = keypoints_z1(kp_tensor->to_f32(), kp_offset, T, kp_tensor->shape.back(), kp_normalised, K_inv);
  e.K = K_inv.inverse();

  // Gravity: static cameras once from the view's (or the first) extrinsic, 3DPW's per frame.
  const bool per_frame = protocol.gravity_per_frame && Tcw.shape.size() == 3 && camera_frame;
  const std::size_t first = camera_frame ? 0 : view * t_block;
  for (std::size_t t = 0; t < (per_frame ? Tu : 1); ++t)
    e.gravity.push_back(gravity_at(t_values, first + t * t_block, tag + ": cam_T"));
  return e;
}

std::string_view to_string(TestSetLayout layout) noexcept {
  switch (layout) {
    case TestSetLayout::kAuthors: return "authors";
    case TestSetLayout::kRobustcap: return "robustcap";
  }
  return "?";
}

TestSetLayout TestSet::layout() const noexcept { return impl_->layout; }
const std::string& TestSet::source() const noexcept { return impl_->source; }
int TestSet::num_sequences() const noexcept { return impl_->num_sequences; }
const std::vector<TestEntryInfo>& TestSet::entries() const noexcept { return impl_->entries; }
TestEntry TestSet::load(std::size_t k) const { return impl_->load(k); }

TestSet read_test_set(const fs::path& test_pt, Dataset dataset, const std::vector<std::string>& not_aligned) {
  auto impl = std::make_shared<Impl>();
  impl->root = io::read_torch_file(test_pt);
  impl->source = test_pt.filename().string();
  impl->dataset = dataset;
  impl->protocol = protocol_of(dataset);
  const io::PyDict* dict = impl->root ? impl->root->as_dict() : nullptr;
  if (!dict)
    throw Error(ErrorKind::kFormat, impl->source + ": expected a dict of lists (docs/evaluation.md), got another object");
  const Lists lists(impl->source, *dict);
  const bool is_3dpw = dataset == Dataset::k3dpw || dataset == Dataset::k3dpwOcc;

  if (lists.has("posec")) {
    if (!is_3dpw)
      throw Error(ErrorKind::kFormat, impl->source + ": holds 'posec' (the authors' 3DPW layout), expected the " +
                                          std::string(to_string(dataset)) + " layout ('pose', 'tran', ... in the world frame)");
    impl->layout = TestSetLayout::kAuthors;
    read_authors_3dpw(*impl, lists);
  } else {
    // AIST++/TotalCapture entries carry every view (cam_K [V,3,3]); robustcap's one ([3,3]).
    const io::PyList& cam_k = lists.get("cam_K", "the authors' layout or robustcap's");
    const io::TorchTensor* first = !cam_k.empty() && cam_k[0] ? cam_k[0]->as_tensor() : nullptr;
    const bool multiview = first && first->shape.size() == 3;
    if (multiview && is_3dpw)
      throw Error(ErrorKind::kFormat, impl->source + ": cam_K[0] is " + shape_string(first->shape) +
                                          " (the authors' AIST++/TotalCapture layout, views inside each entry), expected "
                                          "the 3DPW layout ('posec', 'tranc', ...) or robustcap's");
    impl->layout = multiview ? TestSetLayout::kAuthors : TestSetLayout::kRobustcap;
    if (multiview) {
      read_authors_multiview(*impl, lists, not_aligned);
    } else {
      read_robustcap(*impl, lists, not_aligned);
    }
  }
  if (impl->entries.empty()) throw Error(ErrorKind::kValue, impl->source + ": no entries, expected at least one sequence");
  TestSet set;
  set.impl_ = std::move(impl);
  return set;
}

}  // namespace robustcap::eval
