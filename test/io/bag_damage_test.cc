// Damaged compressed bags (lz4, bz2): read up to the damage, never crash.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <std_msgs/String.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/temp_dir.h"
#include "feeler/io/log_source.h"

namespace feeler::io {
namespace {
namespace fs = std::filesystem;

using testing::TempDir;

// `n` haptic frames "frame1" … at 1 ms steps, in chunks of `chunk_bytes`
// (uncompressed), compressed with `compression`.
void WriteCompressedBag(const std::string& path, int n, uint32_t chunk_bytes,
                        rosbag::compression::CompressionType compression) {
  rosbag::Bag bag(path, rosbag::bagmode::Write);
  bag.setCompression(compression);
  bag.setChunkThreshold(chunk_bytes);
  std_msgs::String s;
  for (int i = 1; i <= n; ++i) {
    s.data = "frame" + std::to_string(i);
    ros::Time t;
    t.fromNSec(i * 1'000'000LL);
    bag.write("/data_opencm", t, s);
  }
}

std::string ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// A top-level record of the bag: its start, op, where its data starts, its length.
struct Record {
  size_t start, data_at;
  uint32_t data_len;
  uint8_t op;
};
std::vector<Record> Records(const std::string& b) {
  std::vector<Record> out;
  size_t i = 13;  // After "#ROSBAG V2.0\n".
  while (i + 8 <= b.size()) {
    uint32_t hl, dl;
    std::memcpy(&hl, &b[i], 4);
    std::memcpy(&dl, &b[i + 4 + hl], 4);
    const size_t op_at = b.find("op=", i + 4);
    out.push_back({i, i + 8 + hl, dl, static_cast<uint8_t>(b[op_at + 3])});
    i += 8 + size_t{hl} + dl;
  }
  return out;
}

// Haptic frames read, checked to be distinct and increasing.
int64_t CountFrames(const std::string& path, RejectionLog* rej) {
  std::string error;
  auto source = OpenLog(path, BagTopics(), &error);
  EXPECT_TRUE(source) << error;
  if (!source) return -1;
  LogEvent e;
  int64_t frames = 0, last_ns = 0;
  while (source->Next(&e))
    if (e.stream == LogStreamId::kHaptic) {
      ++frames;
      EXPECT_GT(e.stamp_ns, last_ns);
      last_ns = e.stamp_ns;
    }
  *rej = source->rejections();
  return frames;
}

struct Codec {
  rosbag::compression::CompressionType type;
  const char* name;
};
const Codec kCodecs[] = {{rosbag::compression::LZ4, "lz4"},
                         {rosbag::compression::BZ2, "bz2"}};

TEST(BagSourceCompressed, IntactCompressedBagIsReadInOnePassWithNothingCounted) {
  for (const Codec& c : kCodecs) {
    TempDir d;
    WriteCompressedBag(d / "c.bag", 3000, 8192, c.type);
    RejectionLog rej;
    EXPECT_EQ(CountFrames(d / "c.bag", &rej), 3000) << c.name;
    EXPECT_EQ(rej.total(), 0) << c.name;
  }
}

TEST(BagSourceCompressed, IndexOffsetWithTheTopBitSetIsHarmlessTheIndexIsNotRead) {
  for (const Codec& c : kCodecs) {
    TempDir d;
    WriteCompressedBag(d / "c.bag", 3000, 8192, c.type);
    std::string b = ReadFile(d / "c.bag");
    // The first IndexData record's first entry: u32 sec, u32 nsec, u32 offset.
    bool changed = false;
    for (const Record& r : Records(b))
      if (r.op == 0x04) {
        b[r.data_at + 11] = static_cast<char>(b[r.data_at + 11] | 0x80);
        changed = true;
        break;
      }
    ASSERT_TRUE(changed) << c.name;
    WriteFile(d / "c.bag", b);
    RejectionLog rej;
    // rosbag would read at that offset (out of bounds, a SEGV); a compressed
    // bag is scanned without its index, so every frame is read and nothing
    // was lost.
    EXPECT_EQ(CountFrames(d / "c.bag", &rej), 3000) << c.name;
    EXPECT_EQ(rej.total(), 0) << c.name;
  }
}

TEST(BagSourceCompressed, FlippedBitInACompressedChunkLosesOnlyThatChunk) {
  for (const Codec& c : kCodecs) {
    TempDir d;
    const int n = 3000;
    WriteCompressedBag(d / "c.bag", n, 8192, c.type);
    std::string b = ReadFile(d / "c.bag");
    std::vector<Record> chunks;
    for (const Record& r : Records(b))
      if (r.op == 0x05) chunks.push_back(r);
    ASSERT_GT(chunks.size(), 10u) << c.name;
    const Record& r = chunks[chunks.size() / 2];
    b[r.data_at + r.data_len / 2] ^= 0x10;
    WriteFile(d / "c.bag", b);
    RejectionLog rej;
    const int64_t frames = CountFrames(d / "c.bag", &rej);
    // One 8 KiB chunk holds ≈ 8192 / 60 ≈ 140 frames: at most about that many
    // are lost (a flip that still decompresses loses one or two records).
    EXPECT_GE(frames, n - 200) << c.name;
    EXPECT_LT(frames, n) << c.name;
    EXPECT_GE(rej.count("bag_corrupt") + rej.count("bag_chunk_lost"), 1) << c.name;
  }
}

TEST(BagSourceCompressed, CorruptedBagHeaderRecordKeepsTheChunksReadable) {
  for (const Codec& c : kCodecs) {
    TempDir d;
    const int n = 3000;
    WriteCompressedBag(d / "c.bag", n, 8192, c.type);
    std::string b = ReadFile(d / "c.bag");
    // The bag header record's header length and first field: garbage.
    for (int i = 13; i < 13 + 12; ++i) b[i] = '\xff';
    WriteFile(d / "c.bag", b);
    RejectionLog rej;
    EXPECT_EQ(CountFrames(d / "c.bag", &rej), n) << c.name;
    EXPECT_EQ(rej.count("bag_corrupt"), 1) << c.name;  // The skipped bag header.
  }
}

}  // namespace
}  // namespace feeler::io
