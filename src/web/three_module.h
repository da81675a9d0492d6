#pragma once
// three.js as an ES module, embedded at build time (cmake/RobustcapWebAssets.cmake) into the
// robustcap_web library that the eval report and the live server both link; size 0 when the build
// found no web/node_modules/three (the report then refuses to be written, the server to serve it).
#include <cstddef>

namespace robustcap::web::assets {
extern const unsigned char kThreeModuleJs[];
extern const std::size_t kThreeModuleJs_size;
}  // namespace robustcap::web::assets
