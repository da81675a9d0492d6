#include "robustcap/io/asf_amc.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "io/text_lines.h"
#include "robustcap/base/error.h"

namespace robustcap::io {
namespace {

using detail::where;
using Tokens = std::vector<std::string_view>;

struct Line {
  Tokens tokens;
  int number = 0;  // 1-based
};

// Non-empty, non-comment lines with their numbers.
std::vector<Line> content_lines(std::string_view text) {
  std::vector<Line> out;
  const auto lines = detail::split_lines(text);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    auto tokens = detail::split_tokens(lines[i]);
    if (tokens.empty() || tokens[0].front() == '#') continue;
    out.push_back({std::move(tokens), static_cast<int>(i) + 1});
  }
  return out;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

bool parse_dof(std::string_view text, AsfDof& dof) {
  static constexpr std::string_view kNames[] = {"tx", "ty", "tz", "rx", "ry", "rz", "l"};
  const std::string l = lower(text);
  for (int i = 0; i < 7; ++i) {
    if (l == kNames[i]) {
      dof = static_cast<AsfDof>(i);
      return true;
    }
  }
  return false;
}

bool valid_axis_order(std::string_view order) {
  if (order.size() != 3) return false;
  bool seen[3] = {false, false, false};
  for (char c : order) {
    const int axis = (c >= 'a' ? c - 'a' + 'A' : c) - 'X';
    if (axis < 0 || axis > 2 || seen[axis]) return false;
    seen[axis] = true;
  }
  return true;
}

std::string upper_order(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  }
  return out;
}

void expect_count(const Line& line, std::size_t count, std::string_view source, std::string_view what) {
  if (line.tokens.size() != count) {
    throw Error(ErrorKind::kFormat, where(source, line.number) + ": " + std::string(what) + ": expected " +
                                        std::to_string(count - 1) + " values, got " +
                                        std::to_string(line.tokens.size() - 1));
  }
}

Eigen::Vector3d vector3(const Line& line, std::size_t first, std::string_view source, std::string_view what) {
  Eigen::Vector3d v;
  for (int k = 0; k < 3; ++k) v[k] = detail::parse_number(line.tokens[first + k], source, line.number, what);
  return v;
}

// Limits values are "(lo hi)" pairs spread over one or more lines; "inf"/"-inf" are allowed here.
double parse_limit(std::string_view token, std::string_view source, int line) {
  const std::string l = lower(token);
  if (l == "inf" || l == "+inf") return std::numeric_limits<double>::infinity();
  if (l == "-inf") return -std::numeric_limits<double>::infinity();
  return detail::parse_number(token, source, line, "a limit");
}

// One parse_asf call: the content lines with a cursor, and what the sections collected. Each
// section reader starts on the section's keyword line and leaves the cursor on the next section's.
class AsfParser {
 public:
  AsfParser(std::string_view text, std::string_view name)
      : name_(name), lines_(content_lines(text)), last_line_(static_cast<int>(detail::split_lines(text).size())) {
    skeleton_.source = std::string(name);
  }

  AsfSkeleton parse() {
    while (i_ < lines_.size()) parse_section();
    check_required_sections();
    convert_angles();
    const std::vector<int> parent_of = parents_from_hierarchy();
    sort_parents_first(parent_of);
    return std::move(skeleton_);
  }

 private:
  bool at_section_line() const { return i_ < lines_.size() && lines_[i_].tokens[0].front() == ':'; }
  bool in_section() const { return i_ < lines_.size() && !at_section_line(); }
  // The line number for errors about the end of a section: the current line, or the file's last.
  int current_or_last_line() const { return i_ < lines_.size() ? lines_[i_].number : last_line_; }

  void parse_section() {
    const Line& line = lines_[i_];
    const std::string key = lower(line.tokens[0]);
    if (key == ":version") {
      ++i_;
    } else if (key == ":name") {
      if (line.tokens.size() >= 2) skeleton_.name = std::string(line.tokens[1]);
      ++i_;
    } else if (key == ":units") {
      parse_units();
    } else if (key == ":documentation") {
      ++i_;
      while (in_section()) ++i_;  // free text
    } else if (key == ":root") {
      parse_root();
    } else if (key == ":bonedata") {
      parse_bonedata();
    } else if (key == ":hierarchy") {
      parse_hierarchy();
    } else {
      throw Error(ErrorKind::kFormat,
                  where(name_, line.number) + ": unknown keyword '" + std::string(line.tokens[0]) + "'");
    }
  }

  void parse_units() {
    ++i_;
    for (; in_section(); ++i_) {
      const Line& u = lines_[i_];
      const std::string ukey = lower(u.tokens[0]);
      expect_count(u, 2, name_, ":units " + ukey);
      if (ukey == "mass") {
        skeleton_.mass_unit = detail::parse_number(u.tokens[1], name_, u.number, "mass unit");
      } else if (ukey == "length") {
        skeleton_.length_unit = detail::parse_number(u.tokens[1], name_, u.number, "length unit");
        if (!(skeleton_.length_unit > 0)) {
          throw Error(ErrorKind::kValue, where(name_, u.number) + ": expected a length unit > 0, got '" +
                                             std::string(u.tokens[1]) + "'");
        }
      } else if (ukey == "angle") {
        const std::string a = lower(u.tokens[1]);
        if (a == "deg" || a == "degree" || a == "degrees") {
          skeleton_.angles_in_degrees = true;
        } else if (a == "rad" || a == "radian" || a == "radians") {
          skeleton_.angles_in_degrees = false;
        } else {
          throw Error(ErrorKind::kFormat, where(name_, u.number) + ": expected angle deg or rad, got '" +
                                              std::string(u.tokens[1]) + "'");
        }
      } else {
        throw Error(ErrorKind::kFormat, where(name_, u.number) + ": unknown keyword '" + std::string(u.tokens[0]) +
                                            "' in :units (expected mass, length or angle)");
      }
    }
  }

  void parse_root() {
    have_root_ = true;
    ++i_;
    for (; in_section(); ++i_) {
      const Line& r = lines_[i_];
      const std::string rkey = lower(r.tokens[0]);
      if (rkey == "order") {
        skeleton_.root_order.clear();
        for (std::size_t k = 1; k < r.tokens.size(); ++k) {
          AsfDof dof;
          if (!parse_dof(r.tokens[k], dof) || dof == AsfDof::kLength) {
            throw Error(ErrorKind::kFormat, where(name_, r.number) +
                                                ": expected a root channel (TX TY TZ RX RY RZ), got '" +
                                                std::string(r.tokens[k]) + "'");
          }
          skeleton_.root_order.push_back(dof);
        }
      } else if (rkey == "axis") {
        expect_count(r, 2, name_, ":root axis");
        if (!valid_axis_order(r.tokens[1])) {
          throw Error(ErrorKind::kFormat, where(name_, r.number) + ": expected an axis order like XYZ, got '" +
                                              std::string(r.tokens[1]) + "'");
        }
        skeleton_.root_axis_order = upper_order(r.tokens[1]);
      } else if (rkey == "position") {
        expect_count(r, 4, name_, ":root position");
        skeleton_.root_position = vector3(r, 1, name_, ":root position");
      } else if (rkey == "orientation") {
        expect_count(r, 4, name_, ":root orientation");
        skeleton_.root_orientation_rad = vector3(r, 1, name_, ":root orientation");
      } else {
        throw Error(ErrorKind::kFormat, where(name_, r.number) + ": unknown keyword '" + std::string(r.tokens[0]) +
                                            "' in :root (expected order, axis, position or orientation)");
      }
    }
  }

  void parse_bonedata() {
    have_bonedata_ = true;
    ++i_;
    while (in_section()) {
      if (lower(lines_[i_].tokens[0]) != "begin") {
        throw Error(ErrorKind::kFormat, where(name_, lines_[i_].number) + ": expected 'begin' of a bone, got '" +
                                            std::string(lines_[i_].tokens[0]) + "'");
      }
      parse_bone();
    }
  }

  // What one begin ... end block has given so far. Axis and limits stay in the file's angle unit
  // until convert_angles().
  struct BoneDraft {
    AsfBone bone;
    Eigen::Vector3d raw_axis = Eigen::Vector3d::Zero();
    std::vector<std::pair<double, double>> raw_limits;
    bool have_name = false;

    std::string label() const { return "bone '" + (have_name ? bone.name : "?") + "'"; }
  };

  void parse_bone() {
    const int begin_line = lines_[i_].number;
    ++i_;
    BoneDraft draft;
    bool ended = false;
    while (i_ < lines_.size()) {
      const Line& b = lines_[i_];
      const std::string bkey = lower(b.tokens[0]);
      const std::string bone_label = draft.label();
      if (bkey == "end") {
        ended = true;
        ++i_;
        break;
      }
      if (at_section_line()) break;
      if (bkey == "limits") {
        parse_limits(b, draft.bone.dofs.size(), bone_label, draft.raw_limits);  // moves past its lines
      } else {
        parse_bone_keyword(b, bkey, bone_label, draft);
        ++i_;
      }
    }
    if (!ended) {
      throw Error(ErrorKind::kFormat, where(name_, current_or_last_line()) + ": file truncated: bone begun at line " +
                                          std::to_string(begin_line) + " has no 'end'");
    }
    if (!draft.have_name) {
      throw Error(ErrorKind::kMissing, where(name_, begin_line) + ": bone without a name");
    }
    if (skeleton_.find_bone(draft.bone.name) >= 0 || lower(draft.bone.name) == "root") {
      throw Error(ErrorKind::kFormat, where(name_, begin_line) + ": bone '" + draft.bone.name + "' defined twice");
    }
    skeleton_.bones.push_back(std::move(draft.bone));
    raw_axes_.push_back(draft.raw_axis);
    raw_limits_.push_back(std::move(draft.raw_limits));
  }

  // One line of a bone block other than begin, end and limits; `key` is its lower-cased keyword.
  void parse_bone_keyword(const Line& b, const std::string& key, const std::string& bone_label, BoneDraft& draft) {
    AsfBone& bone = draft.bone;
    if (key == "id") {
      expect_count(b, 2, name_, bone_label + " id");
      bone.id = static_cast<int>(detail::parse_number(b.tokens[1], name_, b.number, "id"));
    } else if (key == "name") {
      expect_count(b, 2, name_, "bone name");
      bone.name = std::string(b.tokens[1]);
      draft.have_name = true;
    } else if (key == "direction") {
      expect_count(b, 4, name_, bone_label + " direction");
      bone.direction = vector3(b, 1, name_, "direction");
      const double n = bone.direction.norm();
      // Zero-length bones (CMU's 0-length root links) keep a nominal direction.
      if (n > 0) bone.direction /= n;
    } else if (key == "length") {
      expect_count(b, 2, name_, bone_label + " length");
      bone.length = detail::parse_number(b.tokens[1], name_, b.number, "length");
      if (bone.length < 0) {
        throw Error(ErrorKind::kValue, where(name_, b.number) + ": " + bone_label + ": expected a length >= 0, got '" +
                                           std::string(b.tokens[1]) + "'");
      }
    } else if (key == "axis") {
      expect_count(b, 5, name_, bone_label + " axis (3 angles and an order)");
      draft.raw_axis = vector3(b, 1, name_, "axis");
      if (!valid_axis_order(b.tokens[4])) {
        throw Error(ErrorKind::kFormat, where(name_, b.number) + ": " + bone_label +
                                            ": expected an axis order like XYZ, got '" + std::string(b.tokens[4]) +
                                            "'");
      }
      bone.axis_order = upper_order(b.tokens[4]);
    } else if (key == "dof") {
      for (std::size_t k = 1; k < b.tokens.size(); ++k) {
        AsfDof dof;
        if (!parse_dof(b.tokens[k], dof)) {
          throw Error(ErrorKind::kFormat, where(name_, b.number) + ": " + bone_label +
                                              ": expected a dof (rx ry rz tx ty tz l), got '" +
                                              std::string(b.tokens[k]) + "'");
        }
        bone.dofs.push_back(dof);
      }
    } else if (key == "bodymass" || key == "cofmass") {
      // Mass properties carry no kinematics.
    } else {
      throw Error(ErrorKind::kFormat, where(name_, b.number) + ": unknown keyword '" + std::string(b.tokens[0]) +
                                          "' in " + bone_label);
    }
  }

  // A bone's `limits`: numbers (parentheses stripped) from the keyword's line and the following
  // "(" lines until every dof has its pair. Leaves the cursor after the last line read.
  void parse_limits(const Line& keyword_line, std::size_t dof_count, const std::string& bone_label,
                    std::vector<std::pair<double, double>>& limits) {
    if (dof_count == 0) {
      throw Error(ErrorKind::kFormat, where(name_, keyword_line.number) + ": " + bone_label +
                                          ": 'limits' before a 'dof' line (one limit pair per dof)");
    }
    std::vector<double> numbers;
    const std::size_t wanted = 2 * dof_count;
    bool first = true;
    while (i_ < lines_.size() && numbers.size() < wanted) {
      const Line& lim = lines_[i_];
      if (!first && (at_section_line() || lim.tokens[0].front() != '(')) break;
      for (std::size_t k = first ? 1 : 0; k < lim.tokens.size(); ++k) {
        std::string t(lim.tokens[k]);
        std::string cleaned;
        for (char c : t) cleaned += (c == '(' || c == ')') ? ' ' : c;
        for (auto piece : detail::split_tokens(cleaned)) {
          numbers.push_back(parse_limit(piece, name_, lim.number));
        }
      }
      first = false;
      ++i_;
    }
    if (numbers.size() != wanted) {
      throw Error(ErrorKind::kFormat, where(name_, keyword_line.number) + ": " + bone_label + ": expected " +
                                          std::to_string(dof_count) + " limit pairs (one per dof), got " +
                                          std::to_string(numbers.size()) + " numbers");
    }
    for (std::size_t k = 0; k < dof_count; ++k) limits.push_back({numbers[2 * k], numbers[2 * k + 1]});
  }

  // begin, then "parent child child ..." lines, then end. Names are resolved once every bone is known.
  void parse_hierarchy() {
    have_hierarchy_ = true;
    ++i_;
    if (i_ >= lines_.size() || lower(lines_[i_].tokens[0]) != "begin") {
      throw Error(ErrorKind::kFormat, where(name_, current_or_last_line()) + ": expected 'begin' after :hierarchy");
    }
    ++i_;
    bool ended = false;
    while (i_ < lines_.size()) {
      const Line& h = lines_[i_];
      if (lower(h.tokens[0]) == "end") {
        ended = true;
        ++i_;
        break;
      }
      if (at_section_line()) break;
      for (std::size_t k = 1; k < h.tokens.size(); ++k) {
        hierarchy_parents_.push_back(std::string(h.tokens[0]));
        hierarchy_children_.push_back({std::string(h.tokens[k]), h.number});
      }
      ++i_;
    }
    if (!ended) {
      throw Error(ErrorKind::kFormat, where(name_, last_line_) + ": file truncated: :hierarchy has no 'end'");
    }
  }

  void check_required_sections() const {
    if (!have_root_) throw Error(ErrorKind::kMissing, where(name_, last_line_) + ": no :root section");
    if (!have_bonedata_) throw Error(ErrorKind::kMissing, where(name_, last_line_) + ": no :bonedata section");
    if (!have_hierarchy_)
      throw Error(ErrorKind::kFormat, where(name_, last_line_) + ": file truncated: no :hierarchy section");
  }

  // Raw angles to radians, now that :units is known for sure (it comes first in CMU files, but the
  // format does not promise that). Translation and length limits stay in length units.
  void convert_angles() {
    const double angle_scale = skeleton_.angles_in_degrees ? std::numbers::pi / 180.0 : 1.0;
    skeleton_.root_orientation_rad *= angle_scale;
    for (std::size_t b = 0; b < skeleton_.bones.size(); ++b) {
      AsfBone& bone = skeleton_.bones[b];
      bone.axis_rad = raw_axes_[b] * angle_scale;
      for (std::size_t k = 0; k < raw_limits_[b].size(); ++k) {
        const AsfDof dof = bone.dofs[k];
        const bool rotational = dof == AsfDof::kRx || dof == AsfDof::kRy || dof == AsfDof::kRz;
        const double s = rotational ? angle_scale : 1.0;
        bone.limits.push_back({raw_limits_[b][k].first * s, raw_limits_[b][k].second * s});
      }
    }
  }

  // Per bone (file order): the parent's index, -1 for the root. Every bone has exactly one.
  std::vector<int> parents_from_hierarchy() const {
    std::vector<int> parent_of(skeleton_.bones.size(), kNoParentYet);
    for (std::size_t k = 0; k < hierarchy_children_.size(); ++k) {
      const auto& [child_name, line_number] = hierarchy_children_[k];
      const int child = skeleton_.find_bone(child_name);
      if (child < 0) {
        throw Error(ErrorKind::kFormat,
                    where(name_, line_number) + ": :hierarchy names unknown bone '" + child_name + "'");
      }
      int parent = -1;
      if (lower(hierarchy_parents_[k]) != "root") {
        parent = skeleton_.find_bone(hierarchy_parents_[k]);
        if (parent < 0) {
          throw Error(ErrorKind::kFormat, where(name_, line_number) + ": :hierarchy names unknown bone '" +
                                              hierarchy_parents_[k] + "'");
        }
      }
      if (parent_of[child] != kNoParentYet) {
        throw Error(ErrorKind::kFormat, where(name_, line_number) + ": bone '" + child_name +
                                            "' has two parents in :hierarchy");
      }
      parent_of[child] = parent;
    }
    for (std::size_t b = 0; b < skeleton_.bones.size(); ++b) {
      if (parent_of[b] == kNoParentYet) {
        throw Error(ErrorKind::kMissing, where(name_, last_line_) + ": bone '" + skeleton_.bones[b].name +
                                             "' is not in :hierarchy");
      }
    }
    return parent_of;
  }

  // Reorders the bones breadth-first from the root so that parents precede children, and sets
  // AsfBone::parent to the new indices. Bones never reached sit on a cycle.
  void sort_parents_first(const std::vector<int>& parent_of) {
    std::vector<int> order;
    std::vector<int> new_index(skeleton_.bones.size(), -1);
    std::vector<bool> placed(skeleton_.bones.size(), false);
    std::vector<int> frontier = {-1};
    while (!frontier.empty()) {
      std::vector<int> next;
      for (int p : frontier) {
        for (std::size_t b = 0; b < skeleton_.bones.size(); ++b) {
          if (!placed[b] && parent_of[b] == p) {
            placed[b] = true;
            new_index[b] = static_cast<int>(order.size());
            order.push_back(static_cast<int>(b));
            next.push_back(static_cast<int>(b));
          }
        }
      }
      frontier = std::move(next);
    }
    if (order.size() != skeleton_.bones.size()) {
      throw Error(ErrorKind::kFormat, std::string(name_) + ": :hierarchy has a cycle");
    }
    std::vector<AsfBone> sorted;
    for (int b : order) {
      AsfBone bone = skeleton_.bones[b];
      bone.parent = parent_of[b] < 0 ? -1 : new_index[parent_of[b]];
      sorted.push_back(std::move(bone));
    }
    skeleton_.bones = std::move(sorted);
  }

  static constexpr int kNoParentYet = -2;

  std::string_view name_;
  std::vector<Line> lines_;
  int last_line_;  // the file's line count, for errors at its end
  std::size_t i_ = 0;
  AsfSkeleton skeleton_;
  bool have_root_ = false, have_bonedata_ = false, have_hierarchy_ = false;
  // Per bone, in the file's angle unit until convert_angles().
  std::vector<Eigen::Vector3d> raw_axes_;
  std::vector<std::vector<std::pair<double, double>>> raw_limits_;
  // Per :hierarchy link: the parent's name, and the child's name with the line it is on.
  std::vector<std::string> hierarchy_parents_;
  std::vector<std::pair<std::string, int>> hierarchy_children_;
};

}  // namespace

std::string_view to_string(AsfDof dof) noexcept {
  static constexpr std::string_view kNames[] = {"tx", "ty", "tz", "rx", "ry", "rz", "l"};
  return kNames[static_cast<int>(dof)];
}

int AsfSkeleton::find_bone(std::string_view name) const noexcept {
  for (std::size_t i = 0; i < bones.size(); ++i) {
    if (bones[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

math::Mat3d asf_rotation(const Eigen::Vector3d& xyz_rad, std::string_view order) {
  math::Mat3d R = math::Mat3d::Identity();
  for (char c : order) {
    const int axis = (c >= 'a' ? c - 'a' + 'A' : c) - 'X';
    math::Mat3d step = axis == 0   ? math::rotation_x(xyz_rad[0])
                       : axis == 1 ? math::rotation_y(xyz_rad[1])
                                   : math::rotation_z(xyz_rad[2]);
    R = step * R;  // the first letter is applied first, so it ends up rightmost
  }
  return R;
}

AsfSkeleton parse_asf(std::string_view text, std::string_view name) { return AsfParser(text, name).parse(); }

AsfSkeleton read_asf(const std::filesystem::path& path) {
  return parse_asf(detail::read_text_file(path), path.filename().string());
}

AmcMotion parse_amc(std::string_view text, std::string_view name, const AsfSkeleton& skeleton) {
  AmcMotion motion;
  motion.source = std::string(name);
  motion.values_per_frame = static_cast<int>(skeleton.root_order.size());
  for (const AsfBone& bone : skeleton.bones) {
    motion.bone_first_value.push_back(motion.values_per_frame);
    motion.values_per_frame += static_cast<int>(bone.dofs.size());
  }
  const std::vector<Line> lines = content_lines(text);
  const int last_line = static_cast<int>(detail::split_lines(text).size());
  bool degrees = skeleton.angles_in_degrees;
  std::size_t i = 0;
  for (; i < lines.size() && lines[i].tokens[0].front() == ':'; ++i) {
    const std::string key = lower(lines[i].tokens[0]);
    if (key == ":degrees") {
      degrees = true;
    } else if (key == ":radians") {
      degrees = false;
    } else if (key != ":fully-specified") {
      throw Error(ErrorKind::kFormat, where(name, lines[i].number) + ": unknown keyword '" +
                                          std::string(lines[i].tokens[0]) + "'");
    }
  }
  const double angle_scale = degrees ? std::numbers::pi / 180.0 : 1.0;
  const int n_bones = static_cast<int>(skeleton.bones.size());
  std::vector<int> seen(static_cast<std::size_t>(n_bones) + 1, 0);
  int frame_line = 0;

  auto finish_frame = [&](int at_line) {
    if (!seen[0] && !skeleton.root_order.empty()) {
      throw Error(ErrorKind::kMissing, where(name, at_line) + ": frame " + std::to_string(motion.frame_numbers.back()) +
                                           " (line " + std::to_string(frame_line) + "): missing channels of 'root'");
    }
    for (int b = 0; b < n_bones; ++b) {
      if (!seen[b + 1] && !skeleton.bones[b].dofs.empty()) {
        throw Error(ErrorKind::kMissing, where(name, at_line) + ": frame " + std::to_string(motion.frame_numbers.back()) +
                                             " (line " + std::to_string(frame_line) + "): missing channels of bone '" +
                                             skeleton.bones[b].name + "'");
      }
    }
  };

  for (; i < lines.size(); ++i) {
    const Line& line = lines[i];
    if (line.tokens.size() == 1 && (std::isdigit(static_cast<unsigned char>(line.tokens[0].front())) != 0)) {
      if (!motion.frame_numbers.empty()) finish_frame(line.number);
      const double number = detail::parse_number(line.tokens[0], name, line.number, "the frame number");
      const int expected = motion.frame_numbers.empty() ? static_cast<int>(number) : motion.frame_numbers.back() + 1;
      if (number != expected) {
        throw Error(ErrorKind::kFormat, where(name, line.number) + ": frame count disagrees with the data: expected frame " +
                                            std::to_string(expected) + ", got " + std::string(line.tokens[0]));
      }
      motion.frame_numbers.push_back(expected);
      motion.values.resize(motion.values.size() + motion.values_per_frame, 0.0);
      std::fill(seen.begin(), seen.end(), 0);
      frame_line = line.number;
      continue;
    }
    if (motion.frame_numbers.empty()) {
      throw Error(ErrorKind::kFormat, where(name, line.number) + ": expected a frame number, got '" +
                                          std::string(line.tokens[0]) + "'");
    }
    const std::string bone_name(line.tokens[0]);
    int slot;  // 0 = root, b + 1 = bone b
    std::size_t count;
    int first;
    const std::vector<AsfDof>* dofs;
    if (lower(bone_name) == "root") {
      slot = 0;
      dofs = &skeleton.root_order;
      first = 0;
    } else {
      const int b = skeleton.find_bone(bone_name);
      if (b < 0) {
        throw Error(ErrorKind::kFormat, where(name, line.number) + ": unknown bone '" + bone_name + "' (not in " +
                                            skeleton.source + ")");
      }
      slot = b + 1;
      dofs = &skeleton.bones[b].dofs;
      first = motion.bone_first_value[b];
    }
    count = dofs->size();
    if (seen[slot]) {
      throw Error(ErrorKind::kFormat, where(name, line.number) + ": bone '" + bone_name + "' appears twice in frame " +
                                          std::to_string(motion.frame_numbers.back()));
    }
    seen[slot] = 1;
    if (line.tokens.size() - 1 != count) {
      throw Error(ErrorKind::kFormat, where(name, line.number) + ": bone '" + bone_name + "': expected " +
                                          std::to_string(count) + " values, got " +
                                          std::to_string(line.tokens.size() - 1));
    }
    double* out = motion.values.data() + (motion.values.size() - motion.values_per_frame) + first;
    for (std::size_t k = 0; k < count; ++k) {
      const double v = detail::parse_number(line.tokens[k + 1], name, line.number, "a value of '" + bone_name + "'");
      const AsfDof d = (*dofs)[k];
      const bool rotational = d == AsfDof::kRx || d == AsfDof::kRy || d == AsfDof::kRz;
      out[k] = rotational ? v * angle_scale : v;
    }
  }
  if (motion.frame_numbers.empty()) {
    throw Error(ErrorKind::kFormat, where(name, last_line) + ": file truncated: no frames");
  }
  try {
    finish_frame(last_line);
  } catch (const Error& e) {
    throw Error(ErrorKind::kFormat, std::string(e.what()) + " (file truncated?)");
  }
  motion.frames = static_cast<int>(motion.frame_numbers.size());
  return motion;
}

AmcMotion read_amc(const std::filesystem::path& path, const AsfSkeleton& skeleton) {
  return parse_amc(detail::read_text_file(path), path.filename().string(), skeleton);
}

}  // namespace robustcap::io
