// BVH reader/writer: structure, values, CRLF, round trip, the CMU clips and every malformed case.
#include <gtest/gtest.h>

#include <algorithm>

#include <string>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/io/bvh.h"

#include "io/broken_file.h"

namespace robustcap::io {
namespace {

const std::string kData = ROBUSTCAP_TEST_DATA_DIR "/motion/";
const std::string kCmu = ROBUSTCAP_SOURCE_DIR "/data/cmu/";

void expect_tiny(const BvhFile& f) {
  ASSERT_EQ(f.joints.size(), 4u);
  EXPECT_EQ(f.joints[0].name, "Hips");
  EXPECT_EQ(f.joints[1].name, "Chest");
  EXPECT_EQ(f.joints[2].name, "Head");
  EXPECT_EQ(f.find_joint("Leg"), 3);
  EXPECT_EQ(f.find_joint("leg"), -1);  // names are exact
  EXPECT_EQ(f.joints[1].parent, 0);
  EXPECT_EQ(f.joints[2].parent, 1);
  EXPECT_EQ(f.channel_count, 15);
  EXPECT_EQ(f.joints[1].first_channel, 6);
  EXPECT_EQ(f.joints[2].first_channel, 9);
  EXPECT_TRUE(f.joints[2].has_end_site);
  EXPECT_DOUBLE_EQ(f.joints[2].end_site.y(), 3.0);
  EXPECT_DOUBLE_EQ(f.joints[2].offset.z(), 1.0);
  math::EulerOrder order;
  ASSERT_TRUE(f.joints[0].rotation_order(order));
  EXPECT_EQ(order, math::EulerOrder::kYXZ);
  ASSERT_TRUE(f.joints[1].rotation_order(order));
  EXPECT_EQ(order, math::EulerOrder::kXZY);
  EXPECT_EQ(f.joints[0].channels[0], BvhChannel::kXposition);
  EXPECT_EQ(f.frames, 3);
  EXPECT_DOUBLE_EQ(f.frame_time_s, 0.025);
  EXPECT_DOUBLE_EQ(f.fps(), 40.0);
  EXPECT_DOUBLE_EQ(f.frame(1)[0], 1.5);
  EXPECT_DOUBLE_EQ(f.frame(2)[8], -3.0);
}

TEST(BvhReader, ParsesHierarchyChannelsAndFrames) {
  // tiny.bvh: Hips { Chest { Head } Leg }; joints in depth-first order.
  const BvhFile f = read_bvh(kData + "tiny.bvh");
  expect_tiny(f);
  EXPECT_EQ(f.joints[3].name, "Leg");
  EXPECT_EQ(f.joints[3].parent, 0);
  EXPECT_EQ(f.joints[3].first_channel, 12);
}

TEST(BvhReader, CrlfReadsTheSame) {
  const BvhFile lf = read_bvh(kData + "tiny.bvh");
  const BvhFile crlf = read_bvh(kData + "tiny_crlf.bvh");
  ASSERT_EQ(lf.joints.size(), crlf.joints.size());
  for (std::size_t j = 0; j < lf.joints.size(); ++j) {
    EXPECT_EQ(lf.joints[j].name, crlf.joints[j].name);
    EXPECT_EQ(lf.joints[j].channels, crlf.joints[j].channels);
  }
  EXPECT_EQ(lf.values, crlf.values);
  expect_tiny(crlf);
}

TEST(BvhWriter, RoundTripsExactly) {
  const BvhFile f = read_bvh(kData + "tiny.bvh");
  const BvhFile back = parse_bvh(format_bvh(f), "roundtrip.bvh");
  ASSERT_EQ(back.joints.size(), f.joints.size());
  for (std::size_t j = 0; j < f.joints.size(); ++j) {
    EXPECT_EQ(back.joints[j].name, f.joints[j].name);
    EXPECT_EQ(back.joints[j].parent, f.joints[j].parent);
    EXPECT_EQ(back.joints[j].offset, f.joints[j].offset);
    EXPECT_EQ(back.joints[j].channels, f.joints[j].channels);
    EXPECT_EQ(back.joints[j].has_end_site, f.joints[j].has_end_site);
  }
  EXPECT_EQ(back.values, f.values);
  EXPECT_DOUBLE_EQ(back.frame_time_s, f.frame_time_s);
}

TEST(BvhReader, ReadsEveryCmuClip) {
  struct Clip {
    const char* file;
    int frames;
    int joints;
  };
  for (const Clip& c : {Clip{"01_01.bvh", 2752, 31}, Clip{"02_01.bvh", 343, 31}, Clip{"05_06.bvh", 885, 31},
                        Clip{"131_01.bvh", 994, 31}, Clip{"131_02.bvh", 1247, 31}, Clip{"131_03.bvh", 1102, 31}}) {
    SCOPED_TRACE(c.file);
    const BvhFile f = read_bvh(kCmu + c.file);
    EXPECT_EQ(f.frames, c.frames);
    EXPECT_EQ(static_cast<int>(f.joints.size()), c.joints);
    EXPECT_EQ(f.channel_count, 6 + 3 * (c.joints - 1));
    EXPECT_NEAR(f.fps(), 120.0, 0.01);
  }
}

using testing::BrokenCase;

class BvhBroken : public ::testing::TestWithParam<BrokenCase> {};

TEST_P(BvhBroken, FailsWithFileLineAndReason) {
  const BrokenCase& c = GetParam();
  testing::expect_read_fails(c, [&] { read_bvh(kData + "broken/" + c.file); });
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BvhBroken,
    ::testing::Values(
        BrokenCase{"unknown_keyword.bvh", ErrorKind::kFormat, "unknown_keyword.bvh:20:", "unknown keyword 'JIONT'"},
        BrokenCase{"missing_channels.bvh", ErrorKind::kFormat, "missing_channels.bvh:9:", "has no CHANNELS"},
        BrokenCase{"bad_channel_name.bvh", ErrorKind::kFormat, "bad_channel_name.bvh:13:", "got 'Wrotation'"},
        BrokenCase{"wrong_channel_count.bvh", ErrorKind::kFormat, "wrong_channel_count.bvh:34:",
                   "expected 15 channel values, got 14"},
        BrokenCase{"non_numeric.bvh", ErrorKind::kFormat, "non_numeric.bvh:34:", "got 'two'"},
        BrokenCase{"nan_value.bvh", ErrorKind::kValue, "nan_value.bvh:34:", "expected a finite number"},
        BrokenCase{"zero_frame_time.bvh", ErrorKind::kValue, "zero_frame_time.bvh:32:", "expected a frame time > 0"},
        BrokenCase{"truncated_hierarchy.bvh", ErrorKind::kFormat, "truncated_hierarchy.bvh:", "truncated"}));

// Files that are off in a way whose intent is clear are read as the data says, with a warning that
// names the file and line (tests/data/motion/quirks/README.md).
struct QuirkCase {
  const char* file;
  int frames;
  std::vector<std::string> warnings;  // substrings, one per expected warning, in order
};

class BvhQuirk : public ::testing::TestWithParam<QuirkCase> {};

TEST_P(BvhQuirk, ReadAsTheDataSaysWithAWarning) {
  const QuirkCase& c = GetParam();
  const BvhFile f = read_bvh(kData + "quirks/" + c.file);
  EXPECT_EQ(f.frames, c.frames);
  ASSERT_EQ(f.values.size(), static_cast<std::size_t>(f.frames) * f.channel_count);
  const BvhFile tiny = read_bvh(kData + "tiny.bvh");
  // Every frame that was read holds the values of tiny.bvh's frame.
  for (int t = 0; t < std::min(f.frames, tiny.frames); ++t)
    for (int k = 0; k < f.channel_count; ++k) EXPECT_EQ(f.frame(t)[k], tiny.frame(t)[k]) << "frame " << t << " value " << k;
  ASSERT_EQ(f.warnings.size(), c.warnings.size());
  for (std::size_t i = 0; i < c.warnings.size(); ++i) {
    EXPECT_NE(f.warnings[i].find(c.file), std::string::npos) << f.warnings[i];
    EXPECT_NE(f.warnings[i].find(c.warnings[i]), std::string::npos) << f.warnings[i];
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BvhQuirk,
    ::testing::Values(QuirkCase{"frame_count_more.bvh", 3, {":31: 'Frames: 2' but 3 frame lines follow"}},
                      QuirkCase{"frame_count_fewer.bvh", 2, {":31: 'Frames: 3' but 2 frame lines follow"}},
                      QuirkCase{"last_line_cut.bvh", 2,
                                {":35: last frame line cut short (9 of 15 values)", "'Frames: 3' but 2 frame lines"}},
                      QuirkCase{"tabs_crlf_latin1.bvh", 3, {}}));

TEST(BvhReader, KeepsLatin1NamesAsTheirBytes) {
  const BvhFile f = read_bvh(kData + "quirks/tabs_crlf_latin1.bvh");
  EXPECT_EQ(f.joints[0].name, "H\xfc" "fte");
  EXPECT_EQ(f.joints[1].name, "Chest");
}

TEST(BvhReader, MissingFileIsAnIoError) {
  try {
    read_bvh(kData + "no_such_file.bvh");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
    EXPECT_NE(std::string(e.what()).find("no_such_file.bvh"), std::string::npos);
  }
}

}  // namespace
}  // namespace robustcap::io
