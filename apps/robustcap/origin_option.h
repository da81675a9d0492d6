#pragma once
// `--origin start|camera`: where exported motion stands (docs/output-frame.md). One definition so
// that run, demo and convert explain and parse it alike.
#include <CLI/CLI.hpp>

#include <string>

#include "robustcap/eval/result_motion.h"

namespace robustcap::cli {

inline void add_origin_option(CLI::App& app, std::string& origin) {
  origin = "start";
  app.add_option("--origin", origin,
                 "Frame of the exported motion: start = gravity-aligned, Y up, the lowest sole over the take on "
                 "the floor (y = 0) and the first root at the horizontal origin (what Blender and game engines "
                 "expect); camera = the root where the camera saw it (camera axes turned Y-up)")
      ->check(CLI::IsMember({"start", "camera"}))
      ->capture_default_str();
}

// The option's value, already checked by CLI11.
inline eval::OutputOrigin output_origin(const std::string& origin) {
  return eval::parse_output_origin(origin).value_or(eval::OutputOrigin::kStart);
}

}  // namespace robustcap::cli
