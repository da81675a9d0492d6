#include "robustcap/io/bvh.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "io/text_lines.h"
#include "robustcap/base/error.h"

namespace robustcap::io {
namespace {

using detail::where;

struct Token {
  std::string_view text;
  int line = 0;
};

// Token cursor over the HIERARCHY section; every failure names the line it stopped at.
class Cursor {
 public:
  Cursor(std::vector<Token> tokens, std::string_view source, int last_line)
      : tokens_(std::move(tokens)), source_(source), last_line_(last_line) {}

  bool done() const { return pos_ >= tokens_.size(); }
  const Token& peek() const {
    if (done()) throw Error(ErrorKind::kFormat, where(source_, last_line_) + ": file truncated in HIERARCHY");
    return tokens_[pos_];
  }
  Token next() {
    const Token& t = peek();
    ++pos_;
    return t;
  }
  void expect(std::string_view keyword) {
    Token t = next();
    if (t.text != keyword) {
      throw Error(ErrorKind::kFormat, where(source_, t.line) + ": expected '" + std::string(keyword) + "', got '" +
                                          std::string(t.text) + "'");
    }
  }
  double number(std::string_view what) {
    Token t = next();
    return detail::parse_number(t.text, source_, t.line, what);
  }
  std::size_t position() const { return pos_; }

 private:
  std::vector<Token> tokens_;
  std::string_view source_;
  int last_line_;
  std::size_t pos_ = 0;
};

bool parse_channel(std::string_view text, BvhChannel& channel) {
  static constexpr std::string_view kNames[] = {"Xposition", "Yposition", "Zposition",
                                                "Xrotation", "Yrotation", "Zrotation"};
  for (int i = 0; i < 6; ++i) {
    if (detail::iequals(text, kNames[i])) {
      channel = static_cast<BvhChannel>(i);
      return true;
    }
  }
  return false;
}

Eigen::Vector3d parse_offset(Cursor& cursor, const std::string& joint) {
  cursor.expect("OFFSET");
  Eigen::Vector3d offset;
  for (int k = 0; k < 3; ++k) offset[k] = cursor.number("OFFSET of " + joint);
  return offset;
}

// JOINT/ROOT body after the name: "{ OFFSET x y z CHANNELS n ... children }".
void parse_joint(Cursor& cursor, BvhFile& file, int parent, std::string name, int name_line, std::string_view source) {
  const int index = static_cast<int>(file.joints.size());
  file.joints.push_back({});
  file.joints[index].name = std::move(name);
  file.joints[index].parent = parent;
  const std::string joint_name = file.joints[index].name;
  cursor.expect("{");
  file.joints[index].offset = parse_offset(cursor, joint_name);
  const Token channels_token = cursor.next();
  if (channels_token.text != "CHANNELS") {
    throw Error(ErrorKind::kFormat, where(source, channels_token.line) + ": joint '" + joint_name +
                                        "' (line " + std::to_string(name_line) +
                                        ") has no CHANNELS: expected 'CHANNELS', got '" +
                                        std::string(channels_token.text) + "'");
  }
  const Token count_token = cursor.next();
  const double count = detail::parse_number(count_token.text, source, count_token.line, "CHANNELS count");
  if (count != 3 && count != 6) {
    throw Error(ErrorKind::kFormat, where(source, count_token.line) + ": joint '" + joint_name +
                                        "': expected 3 or 6 channels, got '" + std::string(count_token.text) + "'");
  }
  std::vector<BvhChannel> channels;
  for (int c = 0; c < static_cast<int>(count); ++c) {
    const Token t = cursor.next();
    BvhChannel channel;
    if (!parse_channel(t.text, channel)) {
      throw Error(ErrorKind::kFormat, where(source, t.line) + ": joint '" + joint_name +
                                          "': expected a channel name (Xposition ... Zrotation), got '" +
                                          std::string(t.text) + "'");
    }
    for (BvhChannel seen : channels) {
      if (seen == channel) {
        throw Error(ErrorKind::kFormat, where(source, t.line) + ": joint '" + joint_name + "': channel " +
                                            std::string(t.text) + " appears twice");
      }
    }
    channels.push_back(channel);
  }
  file.joints[index].channels = channels;
  file.joints[index].first_channel = file.channel_count;
  file.channel_count += static_cast<int>(channels.size());

  while (true) {
    const Token t = cursor.next();
    if (t.text == "}") return;
    if (t.text == "JOINT") {
      const Token child = cursor.next();
      parse_joint(cursor, file, index, std::string(child.text), child.line, source);
    } else if (t.text == "End") {
      cursor.expect("Site");
      cursor.expect("{");
      file.joints[index].has_end_site = true;
      file.joints[index].end_site = parse_offset(cursor, joint_name + " End Site");
      cursor.expect("}");
    } else {
      throw Error(ErrorKind::kFormat, where(source, t.line) + ": in joint '" + joint_name +
                                          "': expected JOINT, End Site or '}', got unknown keyword '" +
                                          std::string(t.text) + "'");
    }
  }
}

// "Frames: 343" / "Frame Time: 0.0083" (the colon may be separated by spaces); empty when the
// line does not start with the keyword and a colon.
std::vector<std::string_view> header_values(std::string_view line, std::string_view keyword) {
  std::size_t i = 0;
  while (i < line.size() && detail::is_space(line[i])) ++i;
  if (line.substr(i, keyword.size()) != keyword) return {};
  i += keyword.size();
  while (i < line.size() && detail::is_space(line[i])) ++i;
  if (i >= line.size() || line[i] != ':') return {};
  return detail::split_tokens(line.substr(i + 1));
}

}  // namespace

std::string_view to_string(BvhChannel channel) noexcept {
  static constexpr std::string_view kNames[] = {"Xposition", "Yposition", "Zposition",
                                                "Xrotation", "Yrotation", "Zrotation"};
  return kNames[static_cast<int>(channel)];
}

bool BvhJoint::rotation_order(math::EulerOrder& order) const noexcept {
  char axes[4] = {0, 0, 0, 0};
  int n = 0;
  for (BvhChannel c : channels) {
    if (!is_rotation(c)) continue;
    if (n == 3) return false;
    axes[n++] = static_cast<char>('X' + (static_cast<int>(c) - static_cast<int>(BvhChannel::kXrotation)));
  }
  if (n != 3) return false;
  return math::parse_euler_order(std::string_view(axes, 3), order);
}

int BvhFile::find_joint(std::string_view name) const noexcept {
  for (std::size_t i = 0; i < joints.size(); ++i) {
    if (joints[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

BvhFile parse_bvh(std::string_view text, std::string_view name) {
  BvhFile file;
  file.source = std::string(name);
  const auto lines = detail::split_lines(text);

  // Locate MOTION; everything before it is the hierarchy.
  int motion_line = -1;
  std::vector<Token> tokens;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    auto line_tokens = detail::split_tokens(lines[i]);
    if (!line_tokens.empty() && line_tokens[0] == "MOTION") {
      motion_line = static_cast<int>(i);
      break;
    }
    for (auto t : line_tokens) tokens.push_back({t, static_cast<int>(i) + 1});
  }
  const int hierarchy_end_line = motion_line >= 0 ? motion_line + 1 : static_cast<int>(lines.size());
  Cursor cursor(std::move(tokens), name, hierarchy_end_line);
  cursor.expect("HIERARCHY");
  cursor.expect("ROOT");
  const Token root = cursor.next();
  parse_joint(cursor, file, -1, std::string(root.text), root.line, name);
  if (!cursor.done()) {
    const Token extra = cursor.next();
    throw Error(ErrorKind::kFormat, where(name, extra.line) + ": expected MOTION after the ROOT joint, got '" +
                                        std::string(extra.text) + "'");
  }
  if (motion_line < 0) {
    throw Error(ErrorKind::kFormat, where(name, static_cast<int>(lines.size())) +
                                        ": file truncated: expected MOTION section, got end of file");
  }

  std::size_t li = static_cast<std::size_t>(motion_line) + 1;
  auto next_content_line = [&]() -> int {
    while (li < lines.size() && detail::split_tokens(lines[li]).empty()) ++li;
    if (li >= lines.size()) return -1;
    return static_cast<int>(li++);
  };
  int frames_line = next_content_line();
  if (frames_line < 0) throw Error(ErrorKind::kFormat, where(name, static_cast<int>(lines.size())) + ": file truncated: expected 'Frames:', got end of file");
  auto frames_values = header_values(lines[frames_line], "Frames");
  if (frames_values.size() != 1) {
    throw Error(ErrorKind::kFormat, where(name, frames_line + 1) + ": expected 'Frames: N', got '" +
                                        std::string(lines[frames_line]) + "'");
  }
  const double frames = detail::parse_number(frames_values[0], name, frames_line + 1, "Frames");
  if (frames < 0 || frames != std::floor(frames)) {
    throw Error(ErrorKind::kValue, where(name, frames_line + 1) + ": expected a frame count >= 0, got '" +
                                       std::string(frames_values[0]) + "'");
  }
  int time_line = next_content_line();
  if (time_line < 0) throw Error(ErrorKind::kFormat, where(name, static_cast<int>(lines.size())) + ": file truncated: expected 'Frame Time:', got end of file");
  auto time_values = header_values(lines[time_line], "Frame Time");
  if (time_values.size() != 1) {
    throw Error(ErrorKind::kFormat, where(name, time_line + 1) + ": expected 'Frame Time: seconds', got '" +
                                        std::string(lines[time_line]) + "'");
  }
  file.frame_time_s = detail::parse_number(time_values[0], name, time_line + 1, "Frame Time");
  if (!(file.frame_time_s > 0)) {
    throw Error(ErrorKind::kValue, where(name, time_line + 1) + ": expected a frame time > 0 s, got '" +
                                       std::string(time_values[0]) + "'");
  }
  // A frame count that disagrees with the data lines, or a last line cut short, are read as the
  // data says, with a warning (as Blender does); a short line anywhere else is an error.
  // The count only sizes the buffer: a file cannot hold more frames than it has lines.
  const std::size_t data_lines = lines.size() - std::min(lines.size(), li);
  const int declared = static_cast<int>(std::min(frames, 2e9));
  file.values.reserve(std::min(static_cast<std::size_t>(declared), data_lines) * file.channel_count);
  int frame = 0;
  while (true) {
    const int line = next_content_line();
    if (line < 0) break;
    auto values = detail::split_tokens(lines[line]);
    if (static_cast<int>(values.size()) != file.channel_count) {
      const bool last = next_content_line() < 0;
      if (last && static_cast<int>(values.size()) < file.channel_count) {
        file.warnings.push_back(where(name, line + 1) + ": last frame line cut short (" + std::to_string(values.size()) +
                                " of " + std::to_string(file.channel_count) + " values); dropped");
        break;
      }
      throw Error(ErrorKind::kFormat, where(name, line + 1) + ": frame " + std::to_string(frame) + ": expected " +
                                          std::to_string(file.channel_count) + " channel values, got " +
                                          std::to_string(values.size()));
    }
    for (auto v : values) file.values.push_back(detail::parse_number(v, name, line + 1, "a channel value"));
    ++frame;
  }
  if (frame != declared) {
    file.warnings.push_back(where(name, frames_line + 1) + ": 'Frames: " + std::to_string(declared) + "' but " +
                            std::to_string(frame) + " frame lines follow; read " + std::to_string(frame));
  }
  file.frames = frame;
  return file;
}

BvhFile read_bvh(const std::filesystem::path& path) {
  return parse_bvh(detail::read_text_file(path), path.filename().string());
}

namespace {

void append_number(std::string& out, double v) {
  char buffer[40];
  if (v == 0) v = 0;  // no "-0"
  std::snprintf(buffer, sizeof buffer, "%.9g", v);
  out += buffer;
}

void append_joint(std::string& out, const BvhFile& file, int index, int depth) {
  const BvhJoint& joint = file.joints[index];
  const std::string indent(static_cast<std::size_t>(depth), '\t');
  out += indent + (joint.parent < 0 ? "ROOT " : "JOINT ") + joint.name + "\n" + indent + "{\n";
  out += indent + "\tOFFSET";
  for (int k = 0; k < 3; ++k) {
    out += ' ';
    append_number(out, joint.offset[k]);
  }
  out += "\n" + indent + "\tCHANNELS " + std::to_string(joint.channels.size());
  for (BvhChannel c : joint.channels) out += " " + std::string(to_string(c));
  out += "\n";
  for (std::size_t c = 0; c < file.joints.size(); ++c) {
    if (file.joints[c].parent == index) append_joint(out, file, static_cast<int>(c), depth + 1);
  }
  if (joint.has_end_site) {
    out += indent + "\tEnd Site\n" + indent + "\t{\n" + indent + "\t\tOFFSET";
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      append_number(out, joint.end_site[k]);
    }
    out += "\n" + indent + "\t}\n";
  }
  out += indent + "}\n";
}

}  // namespace

std::string format_bvh(const BvhFile& file) {
  if (file.joints.empty()) throw Error(ErrorKind::kValue, file.source + ": cannot write a BVH without joints");
  // Writing depth-first renumbers joints unless they already are in depth-first order with
  // channels laid out in that order; the readers' contract (parents first, channels in file
  // order) makes that hold for everything parse_bvh and the writers produce.
  int expected_channel = 0;
  for (const BvhJoint& j : file.joints) {
    if (j.first_channel != expected_channel) {
      throw Error(ErrorKind::kValue, file.source + ": joint '" + j.name + "' channels start at " +
                                         std::to_string(j.first_channel) + ", expected " +
                                         std::to_string(expected_channel));
    }
    expected_channel += static_cast<int>(j.channels.size());
  }
  if (expected_channel != file.channel_count ||
      file.values.size() != static_cast<std::size_t>(file.frames) * file.channel_count) {
    throw Error(ErrorKind::kValue, file.source + ": expected " + std::to_string(file.frames) + " x " +
                                       std::to_string(file.channel_count) + " values, got " +
                                       std::to_string(file.values.size()));
  }
  std::string out = "HIERARCHY\n";
  append_joint(out, file, 0, 0);
  out += "MOTION\nFrames: " + std::to_string(file.frames) + "\nFrame Time: ";
  append_number(out, file.frame_time_s);
  out += "\n";
  for (int f = 0; f < file.frames; ++f) {
    const double* v = file.frame(f);
    for (int c = 0; c < file.channel_count; ++c) {
      if (c) out += ' ';
      append_number(out, v[c]);
    }
    out += "\n";
  }
  return out;
}

void write_bvh(const std::filesystem::path& path, const BvhFile& file) {
  detail::write_text_file(path, format_bvh(file));
}

}  // namespace robustcap::io
