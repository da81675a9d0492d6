#pragma once
// The motion files of a folder tree, as `dataset build` and `prior fit` take them: .bvh, .amc and
// .npz found recursively, minus those whose file stem matches an --exclude pattern, sorted so
// that what is built never depends on directory order.
#include <fnmatch.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "robustcap/base/error.h"

namespace robustcap::cli {

inline bool is_motion_file(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".bvh" || ext == ".amc" || ext == ".npz";
}

inline std::vector<std::string> split_commas(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string part;
  while (std::getline(ss, part, ','))
    if (!part.empty()) out.push_back(part);
  return out;
}

// Throws robustcap::Error(kIo) when `input` is not a folder, kMissing when it holds no motion file.
inline std::vector<std::filesystem::path> list_motion_files(const std::string& input, const std::string& exclude,
                                                            int* excluded_count = nullptr) {
  namespace fs = std::filesystem;
  const fs::path root(input);
  if (!fs::is_directory(root)) {
    throw Error(ErrorKind::kIo, input + ": expected a folder of motion files, got " +
                                    (fs::exists(root) ? "a file" : "nothing (it does not exist)"));
  }
  const std::vector<std::string> excluded = split_commas(exclude);
  std::vector<fs::path> files;
  int count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(root, fs::directory_options::follow_directory_symlink)) {
    if (!entry.is_regular_file() || !is_motion_file(entry.path())) continue;
    const std::string stem = entry.path().stem().string();
    if (std::any_of(excluded.begin(), excluded.end(),
                    [&](const std::string& pattern) { return fnmatch(pattern.c_str(), stem.c_str(), 0) == 0; })) {
      ++count;
      continue;
    }
    files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw Error(ErrorKind::kMissing, input + ": expected .bvh, .amc or .npz motion files, got none");
  if (excluded_count) *excluded_count = count;
  return files;
}

}  // namespace robustcap::cli
