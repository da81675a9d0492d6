#pragma once
// The browser assets `robustcap serve` carries (embedded at build time by cmake/EmbedFile.cmake):
// the viewer page, three.js (the eval layer's embedded copy, shared) and /body.json.
#include <cstddef>
#include <string_view>

#include "robustcap/body/body_model.h"

namespace robustcap::live {

struct WebAsset {
  const char* content_type;
  const unsigned char* data;
  std::size_t size;
};
// The asset served at `uri`, or nullptr. /body.json is built once per process from `body`.
const WebAsset* find_web_asset(std::string_view uri, const body::BodyModel& body);

}  // namespace robustcap::live
