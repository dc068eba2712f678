#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "common/temp_dir.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"

namespace feeler::io {
namespace {
namespace fs = std::filesystem;

constexpr char kZero[] = "250000250000250000250000250000250000304830480";

using testing::TempDir;

TEST(CsvReader, RejectsWrongHeaderWithFileAndExpectedColumns) {
  TempDir d;
  d.Write("haptic.csv", "stamp,data\n1,x\n");
  HapticStream s;
  std::string error;
  EXPECT_FALSE(s.Open(d.str() + "/haptic.csv", &error));
  EXPECT_NE(error.find("haptic.csv:1: header is 'stamp,data', expected 'stamp_ns,data'"),
            std::string::npos)
      << error;
}

TEST(CsvReader, MissingFileIsAnError) {
  TempDir d;
  MocapStream s;
  std::string error;
  EXPECT_FALSE(s.Open(d.str() + "/mocap.csv", &error));
  EXPECT_NE(error.find("mocap.csv: cannot open"), std::string::npos) << error;
}

TEST(CsvReader, CountsEveryBadRowByReasonAndKeepsTheRest) {
  TempDir d;
  d.Write("mocap.csv",
          "stamp_ns,x,y,z,qx,qy,qz,qw\r\n"
          "100,1,2,3,0,0,0,1\r\n"                // line 2 ok (CRLF)
          "200,1,2,3,0,0,0\n"                    // 3 column_count
          "abc,1,2,3,0,0,0,1\n"                  // 4 bad_stamp
          "300,1,x,3,0,0,0,1\n"                  // 5 bad_number (y)
          "300,1,2,3,0,0,0,1\n"                  // 6 ok (300 not yet accepted)
          "300,1,2,3,0,0,0,1\n"                  // 7 duplicate_stamp
          "250,1,2,3,0,0,0,1\n"                  // 8 stamp_out_of_order
          "400,1,2,3,0,0,0,2\n"                  // 9 bad_quaternion
          "\n"                                   // 10 blank: skipped silently
          "500,1,2,3,nan,0,0,1\n"                // 11 bad_number
          "600,4,5,6,0,0,0.7071068,0.7071068");  // 12 ok, no final newline
  MocapStream s;
  std::string error;
  ASSERT_TRUE(s.Open(d.str() + "/mocap.csv", &error)) << error;
  RejectionLog rej;
  MocapRow row;
  std::vector<int64_t> stamps;
  while (s.Next(&row, &rej)) stamps.push_back(row.stamp_ns);
  EXPECT_EQ(stamps, (std::vector<int64_t>{100, 300, 600}));
  EXPECT_NEAR(row.p_WM.z(), 6.0, 0);
  EXPECT_NEAR(row.q_WM.norm(), 1.0, 1e-12);
  EXPECT_EQ(rej.total(), 7);
  EXPECT_EQ(rej.count("column_count"), 1);
  EXPECT_EQ(rej.count("bad_stamp"), 1);
  // A row with a bad payload (line 5) does not move the order check.
  EXPECT_EQ(rej.count("bad_number"), 2);
  EXPECT_EQ(rej.count("duplicate_stamp"), 1);
  EXPECT_EQ(rej.count("stamp_out_of_order"), 1);
  EXPECT_EQ(rej.count("bad_quaternion"), 1);
  ASSERT_GE(rej.examples().size(), 3u);
  EXPECT_EQ(rej.examples()[0], "mocap.csv:3: 7 columns, expected 8");
  EXPECT_EQ(rej.examples()[1], "mocap.csv:4: stamp_ns: 'abc' is not an integer");
  EXPECT_EQ(rej.examples()[2], "mocap.csv:5: y: 'x' is not a finite number");
}

TEST(CsvReader, HandlesLinesLongerThanTheBuffer) {
  TempDir d;
  std::string text =
      "stamp_ns,data\n1," + std::string(200000, '7') + "\n2," + kZero + "\n";
  d.Write("haptic.csv", text);
  HapticStream s;
  std::string error;
  ASSERT_TRUE(s.Open(d.str() + "/haptic.csv", &error));
  RejectionLog rej;
  HapticRow row;
  ASSERT_TRUE(s.Next(&row, &rej));
  EXPECT_EQ(row.data.size(), 200000u);
  ASSERT_TRUE(s.Next(&row, &rej));
  EXPECT_EQ(row.data, kZero);
  EXPECT_EQ(row.line, 3);
}

TEST(LogInfo, ReadsLogYamlAndRejectsUnknownVersion) {
  TempDir d;
  d.Write("log.yaml", "format_version: 1\nsetup: bench\nmedium: air\ndescription: x\n");
  LogInfo info;
  std::string error;
  ASSERT_TRUE(ReadLogInfo(d.str(), &info, &error)) << error;
  EXPECT_EQ(info.setup, "bench");
  EXPECT_EQ(info.medium, "air");
  EXPECT_FALSE(info.has_truth);
  d.Write("log.yaml", "format_version: 2\n");
  EXPECT_FALSE(ReadLogInfo(d.str(), &info, &error));
  EXPECT_NE(error.find("log.yaml:1: format_version: format_version 2 is not supported"),
            std::string::npos)
      << error;
  EXPECT_FALSE(ReadLogInfo(d.str() + "/nope", &info, &error));
  EXPECT_NE(error.find("no such log directory"), std::string::npos);
}

TEST(DecodeLog, CorruptedRowsAreCountedAndValidOnesDecoded) {
  TempDir d;
  std::string text = "stamp_ns,data\n";
  int64_t stamp = 1000;
  for (int i = 0; i < 60; ++i) text += std::to_string(stamp += 13) + "," + kZero + "\n";
  text += std::to_string(stamp += 13) + ",25000025000\n";  // frame_length
  text +=
      std::to_string(stamp += 13) + "," + std::string(kZero).replace(3, 1, "?") + "\n";
  text += std::to_string(stamp) + "," + kZero + "\n";              // duplicate
  text += "xyz," + std::string(kZero) + "\n";                      // bad_stamp
  text += std::to_string(stamp += 13) + "," + kZero + ",extra\n";  // column_count
  text += std::string("\x01\xff\xfe garbage\n");                   // column_count
  for (int i = 0; i < 5; ++i) text += std::to_string(stamp += 13) + "," + kZero + "\n";
  d.Write("haptic.csv", text);
  pipeline::DecodeLogOptions o;
  o.log_dir = d.str();
  o.output_csv = d.str() + "/out.csv";
  pipeline::DecodeLogSummary sum;
  ASSERT_TRUE(pipeline::DecodeLog(o, &sum)) << sum.error;
  EXPECT_EQ(sum.decoded, 65);
  EXPECT_EQ(sum.rejected, 6);
  EXPECT_EQ(sum.frames_read, 71);
  EXPECT_EQ(sum.rejections.count("frame_length"), 1);
  EXPECT_EQ(sum.rejections.count("frame_non_digit"), 1);
  EXPECT_EQ(sum.rejections.count("duplicate_stamp"), 1);
  EXPECT_EQ(sum.rejections.count("bad_stamp"), 1);
  EXPECT_EQ(sum.rejections.count("column_count"), 2);
  EXPECT_EQ(sum.rejections.examples()[0],
            "haptic.csv:62: data: frame has 11 characters, expected 45");
  std::ifstream in(o.output_csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "stamp_ns,fx,fy,fz,mx,my,mz,theta1,theta2,reset");
  int rows = 0;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, 65);
}

TEST(DecodeLog, FailsClearlyWithoutEnoughValidFrames) {
  TempDir d;
  d.Write("haptic.csv", std::string("stamp_ns,data\n1,") + kZero + "\n2,bad\n");
  pipeline::DecodeLogOptions o;
  o.log_dir = d.str();
  o.output_csv = d.str() + "/out.csv";
  pipeline::DecodeLogSummary sum;
  EXPECT_FALSE(pipeline::DecodeLog(o, &sum));
  EXPECT_NE(sum.error.find("only 1 valid haptic frames, 50 are needed"),
            std::string::npos)
      << sum.error;
  o.log_dir = d.str() + "/missing";
  EXPECT_FALSE(pipeline::DecodeLog(o, &sum));
  EXPECT_NE(sum.error.find("no such log directory"), std::string::npos);
}

}  // namespace
}  // namespace feeler::io
