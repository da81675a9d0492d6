#include "robustcap/base/escape_xml.h"

#include <gtest/gtest.h>

namespace robustcap {
namespace {

TEST(EscapeXml, ReplacesMarkupCharactersAndKeepsTheRest) {
  EXPECT_EQ(escape_xml("a < b && c > \"d\""), "a &lt; b &amp;&amp; c &gt; &quot;d&quot;");
  EXPECT_EQ(escape_xml("131_03.bvh: 24 joints, 60 fps"), "131_03.bvh: 24 joints, 60 fps");
  EXPECT_EQ(escape_xml(""), "");
  // Already-escaped text is escaped again (the function is not idempotent by design).
  EXPECT_EQ(escape_xml("&lt;"), "&amp;lt;");
}

}  // namespace
}  // namespace robustcap
