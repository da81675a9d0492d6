#include "web_assets.h"

#include <mutex>
#include <string>

#include <nlohmann/json.hpp>

namespace robustcap::eval::assets {
extern const unsigned char kThreeModuleJs[];
extern const std::size_t kThreeModuleJs_size;
}  // namespace robustcap::eval::assets

namespace robustcap::live::assets {
extern const unsigned char kViewerHtml[];
extern const std::size_t kViewerHtml_size;
}  // namespace robustcap::live::assets

namespace robustcap::live {

const WebAsset* find_web_asset(std::string_view uri, const body::BodyModel& body) {
  static const WebAsset viewer{"text/html; charset=utf-8", assets::kViewerHtml, assets::kViewerHtml_size};
  static const WebAsset three{"text/javascript", eval::assets::kThreeModuleJs, eval::assets::kThreeModuleJs_size};
  // The skeleton the viewer animates: built on first request (not on the per-frame path).
  static std::once_flag once;
  static std::string body_json;
  static WebAsset body_asset{"application/json", nullptr, 0};
  std::call_once(once, [&body] {
    nlohmann::json rest = nlohmann::json::array();
    for (const auto& j : body.rest_joints()) rest.push_back({j.x(), j.y(), j.z()});
    body_json = nlohmann::json{{"parents", body::kParents}, {"rest_joints", rest}}.dump();
    body_asset.data = reinterpret_cast<const unsigned char*>(body_json.data());
    body_asset.size = body_json.size();
  });
  if (uri == "/" || uri == "/viewer" || uri == "/index.html") return &viewer;
  if (uri == "/assets/three.module.min.js") return three.size ? &three : nullptr;
  if (uri == "/body.json") return &body_asset;
  return nullptr;
}

}  // namespace robustcap::live
