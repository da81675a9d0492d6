#pragma once
// Escaping text for HTML and SVG output (reports, learning curves).
#include <string>
#include <string_view>

namespace robustcap {

// Replaces < > & " with their entities, so the text is safe inside elements and quoted attributes.
std::string escape_xml(std::string_view text);

}  // namespace robustcap
