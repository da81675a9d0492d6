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

AsfSkeleton parse_asf(std::string_view text, std::string_view name) {
  AsfSkeleton skeleton;
  skeleton.source = std::string(name);
  const std::vector<Line> lines = content_lines(text);
  const int last_line = static_cast<int>(detail::split_lines(text).size());
  std::size_t i = 0;
  const double kDeg = std::numbers::pi / 180.0;
  bool have_bonedata = false, have_hierarchy = false, have_root = false;
  // Raw (angle-unit) values; converted once :units is known for sure (it precedes in CMU files,
  // but the format does not promise that).
  std::vector<Eigen::Vector3d> raw_axes;
  std::vector<std::vector<std::pair<double, double>>> raw_limits;
  std::vector<std::pair<std::string, int>> hierarchy_links;  // (parent name, child bone index)
  std::vector<std::pair<std::string, int>> hierarchy_lines;  // child name, line number
  std::vector<std::string> hierarchy_parents;

  auto section_line = [&](const Line& l) { return l.tokens[0].front() == ':'; };

  while (i < lines.size()) {
    const Line& line = lines[i];
    const std::string key = lower(line.tokens[0]);
    if (key == ":version") {
      ++i;
    } else if (key == ":name") {
      if (line.tokens.size() >= 2) skeleton.name = std::string(line.tokens[1]);
      ++i;
    } else if (key == ":units") {
      ++i;
      while (i < lines.size() && !section_line(lines[i])) {
        const Line& u = lines[i];
        const std::string ukey = lower(u.tokens[0]);
        expect_count(u, 2, name, ":units " + ukey);
        if (ukey == "mass") {
          skeleton.mass_unit = detail::parse_number(u.tokens[1], name, u.number, "mass unit");
        } else if (ukey == "length") {
          skeleton.length_unit = detail::parse_number(u.tokens[1], name, u.number, "length unit");
          if (!(skeleton.length_unit > 0)) {
            throw Error(ErrorKind::kValue, where(name, u.number) + ": expected a length unit > 0, got '" +
                                               std::string(u.tokens[1]) + "'");
          }
        } else if (ukey == "angle") {
          const std::string a = lower(u.tokens[1]);
          if (a == "deg" || a == "degree" || a == "degrees") {
            skeleton.angles_in_degrees = true;
          } else if (a == "rad" || a == "radian" || a == "radians") {
            skeleton.angles_in_degrees = false;
          } else {
            throw Error(ErrorKind::kFormat, where(name, u.number) + ": expected angle deg or rad, got '" +
                                                std::string(u.tokens[1]) + "'");
          }
        } else {
          throw Error(ErrorKind::kFormat, where(name, u.number) + ": unknown keyword '" + std::string(u.tokens[0]) +
                                              "' in :units (expected mass, length or angle)");
        }
        ++i;
      }
    } else if (key == ":documentation") {
      ++i;
      while (i < lines.size() && !section_line(lines[i])) ++i;  // free text
    } else if (key == ":root") {
      have_root = true;
      ++i;
      while (i < lines.size() && !section_line(lines[i])) {
        const Line& r = lines[i];
        const std::string rkey = lower(r.tokens[0]);
        if (rkey == "order") {
          skeleton.root_order.clear();
          for (std::size_t k = 1; k < r.tokens.size(); ++k) {
            AsfDof dof;
            if (!parse_dof(r.tokens[k], dof) || dof == AsfDof::kLength) {
              throw Error(ErrorKind::kFormat, where(name, r.number) + ": expected a root channel (TX TY TZ RX RY RZ), got '" +
                                                  std::string(r.tokens[k]) + "'");
            }
            skeleton.root_order.push_back(dof);
          }
        } else if (rkey == "axis") {
          expect_count(r, 2, name, ":root axis");
          if (!valid_axis_order(r.tokens[1])) {
            throw Error(ErrorKind::kFormat, where(name, r.number) + ": expected an axis order like XYZ, got '" +
                                                std::string(r.tokens[1]) + "'");
          }
          skeleton.root_axis_order = upper_order(r.tokens[1]);
        } else if (rkey == "position") {
          expect_count(r, 4, name, ":root position");
          skeleton.root_position = vector3(r, 1, name, ":root position");
        } else if (rkey == "orientation") {
          expect_count(r, 4, name, ":root orientation");
          skeleton.root_orientation_rad = vector3(r, 1, name, ":root orientation");
        } else {
          throw Error(ErrorKind::kFormat, where(name, r.number) + ": unknown keyword '" + std::string(r.tokens[0]) +
                                              "' in :root (expected order, axis, position or orientation)");
        }
        ++i;
      }
    } else if (key == ":bonedata") {
      have_bonedata = true;
      ++i;
      while (i < lines.size() && !section_line(lines[i])) {
        if (lower(lines[i].tokens[0]) != "begin") {
          throw Error(ErrorKind::kFormat, where(name, lines[i].number) + ": expected 'begin' of a bone, got '" +
                                              std::string(lines[i].tokens[0]) + "'");
        }
        const int begin_line = lines[i].number;
        ++i;
        AsfBone bone;
        Eigen::Vector3d axis = Eigen::Vector3d::Zero();
        std::vector<std::pair<double, double>> limits;
        bool ended = false, have_name = false;
        while (i < lines.size()) {
          const Line& b = lines[i];
          const std::string bkey = lower(b.tokens[0]);
          const std::string bone_label = "bone '" + (have_name ? bone.name : "?") + "'";
          if (bkey == "end") {
            ended = true;
            ++i;
            break;
          }
          if (section_line(b)) break;
          if (bkey == "id") {
            expect_count(b, 2, name, bone_label + " id");
            bone.id = static_cast<int>(detail::parse_number(b.tokens[1], name, b.number, "id"));
          } else if (bkey == "name") {
            expect_count(b, 2, name, "bone name");
            bone.name = std::string(b.tokens[1]);
            have_name = true;
          } else if (bkey == "direction") {
            expect_count(b, 4, name, bone_label + " direction");
            bone.direction = vector3(b, 1, name, "direction");
            const double n = bone.direction.norm();
            // Zero-length bones (CMU's 0-length root links) keep a nominal direction.
            if (n > 0) bone.direction /= n;
          } else if (bkey == "length") {
            expect_count(b, 2, name, bone_label + " length");
            bone.length = detail::parse_number(b.tokens[1], name, b.number, "length");
            if (bone.length < 0) {
              throw Error(ErrorKind::kValue, where(name, b.number) + ": " + bone_label +
                                                 ": expected a length >= 0, got '" + std::string(b.tokens[1]) + "'");
            }
          } else if (bkey == "axis") {
            expect_count(b, 5, name, bone_label + " axis (3 angles and an order)");
            axis = vector3(b, 1, name, "axis");
            if (!valid_axis_order(b.tokens[4])) {
              throw Error(ErrorKind::kFormat, where(name, b.number) + ": " + bone_label +
                                                  ": expected an axis order like XYZ, got '" +
                                                  std::string(b.tokens[4]) + "'");
            }
            bone.axis_order = upper_order(b.tokens[4]);
          } else if (bkey == "dof") {
            for (std::size_t k = 1; k < b.tokens.size(); ++k) {
              AsfDof dof;
              if (!parse_dof(b.tokens[k], dof)) {
                throw Error(ErrorKind::kFormat, where(name, b.number) + ": " + bone_label +
                                                    ": expected a dof (rx ry rz tx ty tz l), got '" +
                                                    std::string(b.tokens[k]) + "'");
              }
              bone.dofs.push_back(dof);
            }
          } else if (bkey == "limits") {
            // Gather numbers (parentheses stripped) from this and the following lines until every
            // dof has its pair.
            if (bone.dofs.empty()) {
              throw Error(ErrorKind::kFormat, where(name, b.number) + ": " + bone_label +
                                                  ": 'limits' before a 'dof' line (one limit pair per dof)");
            }
            std::vector<double> numbers;
            const std::size_t wanted = 2 * bone.dofs.size();
            bool first = true;
            while (i < lines.size() && numbers.size() < wanted) {
              const Line& lim = lines[i];
              if (!first && (section_line(lim) || lim.tokens[0].front() != '(')) break;
              for (std::size_t k = first ? 1 : 0; k < lim.tokens.size(); ++k) {
                std::string t(lim.tokens[k]);
                std::string cleaned;
                for (char c : t) cleaned += (c == '(' || c == ')') ? ' ' : c;
                for (auto piece : detail::split_tokens(cleaned)) {
                  numbers.push_back(parse_limit(piece, name, lim.number));
                }
              }
              first = false;
              ++i;
            }
            if (numbers.size() != wanted) {
              throw Error(ErrorKind::kFormat, where(name, b.number) + ": " + bone_label + ": expected " +
                                                  std::to_string(bone.dofs.size()) + " limit pairs (one per dof), got " +
                                                  std::to_string(numbers.size()) + " numbers");
            }
            for (std::size_t k = 0; k < bone.dofs.size(); ++k) limits.push_back({numbers[2 * k], numbers[2 * k + 1]});
            continue;  // i already advanced
          } else if (bkey == "bodymass" || bkey == "cofmass") {
            // Mass properties carry no kinematics.
          } else {
            throw Error(ErrorKind::kFormat, where(name, b.number) + ": unknown keyword '" + std::string(b.tokens[0]) +
                                                "' in " + bone_label);
          }
          ++i;
        }
        if (!ended) {
          throw Error(ErrorKind::kFormat, where(name, i < lines.size() ? lines[i].number : last_line) +
                                              ": file truncated: bone begun at line " + std::to_string(begin_line) +
                                              " has no 'end'");
        }
        if (!have_name) {
          throw Error(ErrorKind::kMissing, where(name, begin_line) + ": bone without a name");
        }
        if (skeleton.find_bone(bone.name) >= 0 || lower(bone.name) == "root") {
          throw Error(ErrorKind::kFormat, where(name, begin_line) + ": bone '" + bone.name + "' defined twice");
        }
        skeleton.bones.push_back(std::move(bone));
        raw_axes.push_back(axis);
        raw_limits.push_back(std::move(limits));
      }
    } else if (key == ":hierarchy") {
      have_hierarchy = true;
      ++i;
      if (i >= lines.size() || lower(lines[i].tokens[0]) != "begin") {
        throw Error(ErrorKind::kFormat, where(name, i < lines.size() ? lines[i].number : last_line) +
                                            ": expected 'begin' after :hierarchy");
      }
      ++i;
      bool ended = false;
      while (i < lines.size()) {
        const Line& h = lines[i];
        if (lower(h.tokens[0]) == "end") {
          ended = true;
          ++i;
          break;
        }
        if (section_line(h)) break;
        for (std::size_t k = 1; k < h.tokens.size(); ++k) {
          hierarchy_parents.push_back(std::string(h.tokens[0]));
          hierarchy_lines.push_back({std::string(h.tokens[k]), h.number});
        }
        ++i;
      }
      if (!ended) {
        throw Error(ErrorKind::kFormat, where(name, last_line) + ": file truncated: :hierarchy has no 'end'");
      }
    } else {
      throw Error(ErrorKind::kFormat, where(name, line.number) + ": unknown keyword '" + std::string(line.tokens[0]) + "'");
    }
  }
  if (!have_root) throw Error(ErrorKind::kMissing, where(name, last_line) + ": no :root section");
  if (!have_bonedata) throw Error(ErrorKind::kMissing, where(name, last_line) + ": no :bonedata section");
  if (!have_hierarchy) throw Error(ErrorKind::kFormat, where(name, last_line) + ": file truncated: no :hierarchy section");

  const double angle_scale = skeleton.angles_in_degrees ? kDeg : 1.0;
  skeleton.root_orientation_rad *= angle_scale;
  for (std::size_t b = 0; b < skeleton.bones.size(); ++b) {
    AsfBone& bone = skeleton.bones[b];
    bone.axis_rad = raw_axes[b] * angle_scale;
    for (std::size_t k = 0; k < raw_limits[b].size(); ++k) {
      const bool rotational = bone.dofs[k] == AsfDof::kRx || bone.dofs[k] == AsfDof::kRy || bone.dofs[k] == AsfDof::kRz;
      const double s = rotational ? angle_scale : 1.0;
      bone.limits.push_back({raw_limits[b][k].first * s, raw_limits[b][k].second * s});
    }
  }

  // Parents from :hierarchy, then reorder so parents precede children.
  std::vector<int> parent_of(skeleton.bones.size(), -2);
  for (std::size_t k = 0; k < hierarchy_lines.size(); ++k) {
    const int child = skeleton.find_bone(hierarchy_lines[k].first);
    if (child < 0) {
      throw Error(ErrorKind::kFormat, where(name, hierarchy_lines[k].second) + ": :hierarchy names unknown bone '" +
                                          hierarchy_lines[k].first + "'");
    }
    int parent = -1;
    if (lower(hierarchy_parents[k]) != "root") {
      parent = skeleton.find_bone(hierarchy_parents[k]);
      if (parent < 0) {
        throw Error(ErrorKind::kFormat, where(name, hierarchy_lines[k].second) + ": :hierarchy names unknown bone '" +
                                            hierarchy_parents[k] + "'");
      }
    }
    if (parent_of[child] != -2) {
      throw Error(ErrorKind::kFormat, where(name, hierarchy_lines[k].second) + ": bone '" + hierarchy_lines[k].first +
                                          "' has two parents in :hierarchy");
    }
    parent_of[child] = parent;
  }
  for (std::size_t b = 0; b < skeleton.bones.size(); ++b) {
    if (parent_of[b] == -2) {
      throw Error(ErrorKind::kMissing, where(name, last_line) + ": bone '" + skeleton.bones[b].name +
                                           "' is not in :hierarchy");
    }
  }
  std::vector<int> order;
  std::vector<int> new_index(skeleton.bones.size(), -1);
  std::vector<bool> placed(skeleton.bones.size(), false);
  // Breadth-first from the root; bones never reached sit on a cycle.
  std::vector<int> frontier = {-1};
  while (!frontier.empty()) {
    std::vector<int> next;
    for (int p : frontier) {
      for (std::size_t b = 0; b < skeleton.bones.size(); ++b) {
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
  if (order.size() != skeleton.bones.size()) {
    throw Error(ErrorKind::kFormat, std::string(name) + ": :hierarchy has a cycle");
  }
  std::vector<AsfBone> sorted;
  for (int b : order) {
    AsfBone bone = skeleton.bones[b];
    bone.parent = parent_of[b] < 0 ? -1 : new_index[parent_of[b]];
    sorted.push_back(std::move(bone));
  }
  skeleton.bones = std::move(sorted);
  return skeleton;
}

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
