// LogSource over log directories and bags; bag ↔ directory conversion.
#include "feeler/io/log_source.h"

#include <geometry_msgs/PoseStamped.h>
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>
#include <std_msgs/Float64.h>
#include <std_msgs/Int32MultiArray.h>
#include <std_msgs/String.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "common/temp_dir.h"
#include "feeler/io/log_convert.h"

namespace feeler::io {
namespace {
namespace fs = std::filesystem;

using testing::TempDir;

// A mission log with all five streams at different rates, fixed seed. Stamps
// start at 1 ms (a bag cannot hold time 0). Mocap stamps tie with haptic ones
// every 10 ms to pin the tie order.
void WriteTestLog(const TempDir& d, int haptic_rows) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::ostringstream haptic, cmd, mocap, imu, depth;
  haptic << "stamp_ns,data\n";
  cmd << "stamp_ns,ticks1,ticks2\n";
  mocap << "stamp_ns,x,y,z,qx,qy,qz,qw\n";
  imu << "stamp_ns,wx,wy,wz,ax,ay,az\n";
  depth << "stamp_ns,depth_m\n";
  mocap.precision(9);
  imu.precision(7);
  for (int i = 0; i < haptic_rows; ++i) {
    const int64_t t = 1'000'000 + int64_t{i} * 1'000'000;  // 1 kHz
    char frame[64];
    std::snprintf(frame, sizeof(frame), "%06d%06d250000250000250000250000%04d%04d0",
                  250000 + i % 1000, 249000 + (i * 7) % 2000, 3048 - i % 50, 3048);
    haptic << t << "," << frame << "\n";
    if (i % 20 == 0)
      cmd << t + 3 << "," << 1676 + i % 100 << "," << 2048 - i % 30 << "\n";
    if (i % 10 == 0) {
      Eigen::Quaterniond q(1.0, 0.1 * u(rng), 0.1 * u(rng), 0.7 * u(rng));
      q.normalize();
      mocap << t << "," << u(rng) << "," << u(rng) << "," << -0.5 + 0.1 * u(rng) << ","
            << q.x() << "," << q.y() << "," << q.z() << "," << q.w() << "\n";
    }
    if (i % 5 == 2)
      imu << t + 500 << "," << 0.01 * u(rng) << "," << 0.01 * u(rng) << "," << u(rng)
          << "," << u(rng) << "," << u(rng) << "," << 9.81 + 0.1 * u(rng) << "\n";
    if (i % 50 == 7) depth << t << "," << 0.5 + 0.01 * u(rng) << "\n";
  }
  d.Write("log.yaml",
          "format_version: 1\nsetup: mission\nmedium: water\ndescription: t\n");
  d.Write("haptic.csv", haptic.str());
  d.Write("motor_cmd.csv", cmd.str());
  d.Write("mocap.csv", mocap.str());
  d.Write("imu.csv", imu.str());
  d.Write("depth.csv", depth.str());
}

// Every event of a source, with the haptic text copied.
struct Event {
  LogEvent e;
  std::string text;
};
std::vector<Event> ReadAll(LogSource* source) {
  std::vector<Event> out;
  LogEvent e;
  while (source->Next(&e)) out.push_back({e, std::string(e.haptic.data)});
  return out;
}
std::vector<Event> ReadAll(const std::string& path, RejectionLog* rejections = nullptr) {
  std::string error;
  auto source = OpenLog(path, BagTopics(), &error);
  EXPECT_TRUE(source) << error;
  if (!source) return {};
  auto out = ReadAll(source.get());
  EXPECT_NEAR(source->progress(), 1.0, 1e-12);
  if (rejections) *rejections = source->rejections();
  return out;
}

// Rows are equal; quaternions are normalised again on each read, which may
// move their last bit, hence 1e-15.
void ExpectSameEvents(const std::vector<Event>& a, const std::vector<Event>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    const LogEvent &x = a[i].e, &y = b[i].e;
    ASSERT_EQ(x.stream, y.stream) << "event " << i;
    ASSERT_EQ(x.stamp_ns, y.stamp_ns) << "event " << i;
    switch (x.stream) {
      case LogStreamId::kHaptic:
        EXPECT_EQ(a[i].text, b[i].text);
        break;
      case LogStreamId::kMotorCmd:
        EXPECT_EQ(x.motor_cmd.ticks1, y.motor_cmd.ticks1);
        EXPECT_EQ(x.motor_cmd.ticks2, y.motor_cmd.ticks2);
        break;
      case LogStreamId::kMocap:
        EXPECT_EQ(x.mocap.p_WM, y.mocap.p_WM);
        EXPECT_LT((x.mocap.q_WM.coeffs() - y.mocap.q_WM.coeffs()).norm(), 1e-15);
        break;
      case LogStreamId::kImu:
        EXPECT_EQ(x.imu.w_B, y.imu.w_B);
        EXPECT_EQ(x.imu.a_B, y.imu.a_B);
        break;
      case LogStreamId::kDepth:
        EXPECT_EQ(x.depth.depth_m, y.depth.depth_m);
        break;
    }
  }
}

TEST(BagTopics, RejectsBadAndRepeatedNames) {
  std::string error;
  EXPECT_TRUE(BagTopics().IsValid(&error)) << error;
  BagTopics t;
  t.imu = "bluerov2/imu";
  EXPECT_FALSE(t.IsValid(&error));
  EXPECT_NE(error.find("topic for imu: 'bluerov2/imu'"), std::string::npos) << error;
  t = BagTopics();
  t.depth = t.haptic;
  EXPECT_FALSE(t.IsValid(&error));
  EXPECT_NE(error.find("used for both haptic and depth"), std::string::npos) << error;
  t = BagTopics();
  t.mocap = "/a b";
  EXPECT_FALSE(t.IsValid(&error));
}

TEST(LogSource, DirectoryMergesAllStreamsInStampOrder) {
  TempDir d;
  WriteTestLog(d, 1000);
  std::string error;
  auto source = OpenLog(d.str(), BagTopics(), &error);
  ASSERT_TRUE(source) << error;
  EXPECT_FALSE(source->is_bag());
  EXPECT_EQ(source->info().setup, "mission");
  const auto events = ReadAll(source.get());
  ASSERT_EQ(events.size(), 1000u + 50 + 100 + 200 + 20);
  for (size_t i = 1; i < events.size(); ++i) {
    const LogEvent &a = events[i - 1].e, &b = events[i].e;
    ASSERT_TRUE(a.stamp_ns < b.stamp_ns ||
                (a.stamp_ns == b.stamp_ns && a.stream < b.stream))
        << "event " << i;
  }
  // t = 1 ms: haptic, mocap, then the 3 ns later motor command.
  EXPECT_EQ(events[0].e.stream, LogStreamId::kHaptic);
  EXPECT_EQ(events[1].e.stream, LogStreamId::kMocap);
  EXPECT_EQ(events[2].e.stream, LogStreamId::kMotorCmd);
  EXPECT_EQ(events[2].e.motor_cmd.ticks1, 1676);
  EXPECT_EQ(source->counts()[static_cast<int>(LogStreamId::kImu)], 200);
  EXPECT_EQ(source->rejections().total(), 0);
}

TEST(LogSource, DirectoryReadAheadKeepsTextsOrderAndRejectionsOverManyBatches) {
  // Several thousand events (batches of 4096 go between the threads), with a
  // stamp out of order every 700 rows: every frame's text is its own row's,
  // the rejections are counted once each with their lines in order.
  TempDir d;
  std::ostringstream haptic, mocap;
  haptic << "stamp_ns,data\n";
  mocap << "stamp_ns,x,y,z,qx,qy,qz,qw\n";
  std::vector<std::string> expected_text;
  std::vector<int64_t> bad_lines;
  for (int i = 0; i < 12000; ++i) {
    const int64_t t = 1'000'000 + int64_t{i} * 1'000'000;
    const bool bad = i % 700 == 350;
    haptic << (bad ? int64_t{5} : t) << ",frame" << i << "\n";
    if (bad)
      bad_lines.push_back(i + 2);  // 1-based, after the header
    else
      expected_text.push_back("frame" + std::to_string(i));
    if (i % 2 == 0) mocap << t + 1 << ",0.1,0.2,-0.5,0,0,0,1\n";
  }
  d.Write("haptic.csv", haptic.str());
  d.Write("mocap.csv", mocap.str());
  RejectionLog rejections;
  const auto events = ReadAll(d.str(), &rejections);
  std::vector<std::string> text;
  int64_t mocap_events = 0, last_stamp = 0;
  for (const Event& e : events) {
    EXPECT_GE(e.e.stamp_ns, last_stamp);
    last_stamp = e.e.stamp_ns;
    if (e.e.stream == LogStreamId::kHaptic) text.push_back(e.text);
    if (e.e.stream == LogStreamId::kMocap) ++mocap_events;
  }
  EXPECT_EQ(text, expected_text);
  EXPECT_EQ(mocap_events, 6000);
  ASSERT_EQ(rejections.count("stamp_out_of_order"),
            static_cast<int64_t>(bad_lines.size()));
  ASSERT_EQ(rejections.examples().size(), bad_lines.size());
  for (size_t k = 0; k < bad_lines.size(); ++k)
    EXPECT_NE(
        rejections.examples()[k].find("haptic.csv:" + std::to_string(bad_lines[k]) + ":"),
        std::string::npos)
        << rejections.examples()[k];
  // A source left after a few events stops its reading at once.
  std::string error;
  auto source = OpenLog(d.str(), BagTopics(), &error);
  ASSERT_TRUE(source) << error;
  LogEvent e;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(source->Next(&e));
  source.reset();
}

TEST(LogSource, DirectoryNeedsHapticOnlyAndReportsMissingInput) {
  TempDir d;
  std::string error;
  EXPECT_FALSE(OpenLog(d / "none", BagTopics(), &error));
  EXPECT_NE(error.find("none: no such log directory"), std::string::npos) << error;
  EXPECT_FALSE(OpenLog(d.str(), BagTopics(), &error));
  EXPECT_NE(error.find("haptic.csv: cannot open"), std::string::npos) << error;
  d.Write("haptic.csv", "stamp_ns,data\n5,abc\n3,def\n9,ghi\n");
  auto source = OpenLog(d.str(), BagTopics(), &error);
  ASSERT_TRUE(source) << error;
  const auto events = ReadAll(source.get());
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[1].text, "ghi");
  EXPECT_EQ(source->rejections().count("stamp_out_of_order"), 1);
  EXPECT_FALSE(OpenLog(d / "missing.bag", BagTopics(), &error));
  EXPECT_NE(error.find("missing.bag: no such bag file"), std::string::npos) << error;
}

TEST(LogConvert, DirectoryToBagToDirectoryGivesIdenticalRows) {
  TempDir d, out;
  WriteTestLog(d, 1500);
  LogInfo info;
  info.directory = d.str();
  ConvertSummary summary;
  std::string error;
  ASSERT_TRUE(WriteBag(info, out / "log.bag", BagTopics(), &summary, &error)) << error;
  EXPECT_EQ(summary.written[0], 1500);
  EXPECT_EQ(summary.rejections.total(), 0);
  const auto original = ReadAll(d.str());
  const auto from_bag = ReadAll(out / "log.bag");
  ExpectSameEvents(original, from_bag);

  std::string err2;
  auto bag = OpenLog(out / "log.bag", BagTopics(), &err2);
  ASSERT_TRUE(bag) << err2;
  EXPECT_TRUE(bag->is_bag());
  EXPECT_EQ(bag->info().directory, out.str());  // No log.yaml beside it: defaults.
  EXPECT_EQ(bag->info().setup, "mission");
  ASSERT_TRUE(WriteLogDirectory(bag.get(), out / "back", &summary, &error)) << error;
  EXPECT_EQ(summary.total_written(), static_cast<int64_t>(original.size()));
  ExpectSameEvents(original, ReadAll(out / "back"));
}

// rosbag loads and unloads its encryptor plugin through class_loader when a
// bag is made, opened, closed and destroyed, and class_loader does not lock
// loading against unloading (reconstruct reads a bag in two threads at once).
// Four threads each open, read whole and close the bag, or write a copy, 25
// times; every pass must see every event.
TEST(BagSource, OpensReadsAndWritesBagsInSeveralThreadsAtOnce) {
  TempDir d, out;
  WriteTestLog(d, 200);
  LogInfo info;
  info.directory = d.str();
  ConvertSummary summary;
  std::string error;
  ASSERT_TRUE(WriteBag(info, out / "log.bag", BagTopics(), &summary, &error)) << error;
  const size_t expected = ReadAll(out / "log.bag").size();
  ASSERT_GT(expected, 200u);
  std::atomic<int> failures{0};
  std::vector<std::string> first_error(4);
  std::vector<std::thread> threads;
  for (int k = 0; k < 4; ++k)
    threads.emplace_back([&, k] {
      for (int i = 0; i < 25; ++i) {
        std::string e;
        if (k == 3) {
          ConvertSummary s;
          if (!WriteBag(info, out / ("copy" + std::to_string(i) + ".bag"), BagTopics(),
                        &s, &e)) {
            ++failures;
            if (first_error[k].empty()) first_error[k] = e;
          }
          continue;
        }
        auto source = OpenLog(out / "log.bag", BagTopics(), &e);
        size_t n = 0;
        LogEvent ev;
        if (source)
          while (source->Next(&ev)) ++n;
        if (!source || n != expected || source->rejections().total() != 0) {
          ++failures;
          if (first_error[k].empty())
            first_error[k] = e.empty() ? "read " + std::to_string(n) + " events" : e;
        }
      }
    });
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0)
      << first_error[0] << first_error[1] << first_error[2] << first_error[3];
  EXPECT_EQ(ReadAll(out / "copy24.bag").size(), expected);
}

TEST(LogConvert, StampZeroCannotBeStoredInABagAndIsCounted) {
  TempDir d, out;
  d.Write("haptic.csv", "stamp_ns,data\n0,abc\n10,def\n");
  d.Write("motor_cmd.csv", "stamp_ns,ticks1,ticks2\n0,1,2\n");
  LogInfo info;
  info.directory = d.str();
  ConvertSummary summary;
  std::string error;
  ASSERT_TRUE(WriteBag(info, out / "z.bag", BagTopics(), &summary, &error)) << error;
  EXPECT_EQ(summary.not_storable, 2);
  EXPECT_EQ(summary.rejections.count("stamp_not_storable"), 2);
  const auto events = ReadAll(out / "z.bag");
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].e.stamp_ns, 10);
}

ros::Time At(int64_t ns) {
  ros::Time t;
  t.fromNSec(ns);
  return t;
}

geometry_msgs::PoseStamped Pose(int64_t stamp_ns, double x) {
  geometry_msgs::PoseStamped p;
  p.header.stamp = At(stamp_ns);
  p.header.frame_id = "world";
  p.pose.position.x = x;
  p.pose.orientation.w = 1;
  return p;
}

TEST(BagSource, SortsHeaderStampsWithinTheWindowAndCountsBadMessages) {
  TempDir d;
  const BagTopics topics;
  {
    rosbag::Bag bag(d / "b.bag", rosbag::bagmode::Write);
    std_msgs::String s;
    for (int i = 1; i <= 20; ++i) {
      s.data = "frame" + std::to_string(i);
      bag.write(topics.haptic, At(i * 100'000'000LL), s);  // 0.1 s … 2.0 s
    }
    // Poses stamped 50 ms before their record time: must come between frames.
    bag.write(topics.mocap, At(350'000'000), Pose(300'000'000, 1.0));
    bag.write(topics.mocap, At(450'000'000), Pose(400'000'000, 2.0));
    // Stamped 1.5 s before record time: beyond the window → out of order.
    bag.write(topics.mocap, At(1'950'000'000), Pose(450'000'000, 3.0));
    geometry_msgs::PoseStamped bad_q = Pose(500'000'000, 4.0);
    bad_q.pose.orientation.w = 2.0;
    bag.write(topics.mocap, At(520'000'000), bad_q);  // mocap message 3 in record order
    geometry_msgs::PoseStamped nan = Pose(600'000'000, std::nan(""));
    bag.write(topics.mocap, At(620'000'000), nan);  // mocap message 4
    std_msgs::Int32MultiArray three;
    three.data = {1, 2, 3};
    bag.write(topics.motor_cmd, At(700'000'000), three);  // motor message 1
    std_msgs::Int32MultiArray two;
    two.data = {1700, 2000};
    bag.write(topics.motor_cmd, At(710'000'000), two);
    std_msgs::Float64 wrong;  // A Float64 on the IMU topic.
    wrong.data = 1.0;
    bag.write(topics.imu, At(800'000'000), wrong);
    std_msgs::Float64 depth;
    depth.data = std::numeric_limits<double>::infinity();
    bag.write(topics.depth, At(900'000'000), depth);
    depth.data = 0.75;
    bag.write(topics.depth, At(910'000'000), depth);
    bag.write("/other/topic", At(920'000'000), depth);  // Not part of the log.
    s.data = "a,b";
    bag.write(topics.haptic, At(2'100'000'000), s);
  }
  RejectionLog rej;
  const auto events = ReadAll(d / "b.bag", &rej);
  std::vector<int64_t> stamps;
  for (const auto& e : events) stamps.push_back(e.e.stamp_ns);
  ASSERT_TRUE(std::is_sorted(stamps.begin(), stamps.end()));
  ASSERT_EQ(events.size(), 20u + 2 + 1 + 1);
  EXPECT_EQ(events[2].e.stream, LogStreamId::kHaptic);  // 0.3 s frame first (tie order)
  EXPECT_EQ(events[3].e.stream, LogStreamId::kMocap);
  EXPECT_EQ(events[3].e.mocap.p_WM.x(), 1.0);
  EXPECT_EQ(events[3].e.stamp_ns, 300'000'000);
  EXPECT_EQ(events[5].e.mocap.p_WM.x(), 2.0);
  EXPECT_EQ(events[0].text, "frame1");
  EXPECT_EQ(events[0].e.haptic.line, 1);
  EXPECT_EQ(rej.count("stamp_out_of_order"), 1);
  EXPECT_EQ(rej.count("bad_quaternion"), 1);
  EXPECT_EQ(rej.count("bad_number"), 2);
  EXPECT_EQ(rej.count("bad_array_length"), 1);
  EXPECT_EQ(rej.count("wrong_message_type"), 1);
  EXPECT_EQ(rej.count("bad_frame_text"), 1);
  EXPECT_EQ(rej.total(), 7);
  const auto& ex = rej.examples();
  EXPECT_NE(
      std::find(
          ex.begin(), ex.end(),
          "b.bag:/qualisys/bluerov2/pose:3: pose.orientation: norm 2.000000 is not 1"),
      ex.end());
  EXPECT_NE(
      std::find(ex.begin(), ex.end(),
                "b.bag:/bluerov2/imu:1: type std_msgs/Float64, expected sensor_msgs/Imu"),
      ex.end());
  EXPECT_NE(
      std::find(ex.begin(), ex.end(),
                "b.bag:/motor_position:1: data: 3 values, expected 2 (ticks1, ticks2)"),
      ex.end());
}

TEST(BagSource, UsesLogYamlBesideTheBag) {
  TempDir d;
  {
    rosbag::Bag bag(d / "b.bag", rosbag::bagmode::Write);
    std_msgs::String s;
    s.data = "x";
    bag.write("/data_opencm", At(5), s);
  }
  d.Write("log.yaml", "format_version: 1\nsetup: bench\nmedium: air\n");
  std::string error;
  auto source = OpenLog(d / "b.bag", BagTopics(), &error);
  ASSERT_TRUE(source) << error;
  EXPECT_EQ(source->info().setup, "bench");
  EXPECT_EQ(source->info().medium, "air");
  d.Write("log.yaml", "format_version: 9\n");
  EXPECT_FALSE(OpenLog(d / "b.bag", BagTopics(), &error));
  EXPECT_NE(error.find("log.yaml:1: format_version"), std::string::npos) << error;
}

// Writes `n` haptic frames and n/10 poses; small chunks when `chunk_bytes` > 0.
void WriteLongBag(const std::string& path, int n, uint32_t chunk_bytes) {
  rosbag::Bag bag(path, rosbag::bagmode::Write);
  if (chunk_bytes) bag.setChunkThreshold(chunk_bytes);
  std_msgs::String s;
  for (int i = 1; i <= n; ++i) {
    s.data = "frame" + std::to_string(i);
    bag.write("/data_opencm", At(i * 1'000'000LL), s);
    if (i % 10 == 0)
      bag.write("/qualisys/bluerov2/pose", At(i * 1'000'000LL + 10),
                Pose(i * 1'000'000LL, i));
  }
}

// Returns how many haptic frames were read and checks they are 1, 2, … (a prefix).
int64_t ReadTruncated(const std::string& path, int64_t keep_bytes, RejectionLog* rej) {
  fs::resize_file(path, keep_bytes);
  const auto events = ReadAll(path, rej);
  int64_t frames = 0;
  for (const auto& e : events)
    if (e.e.stream == LogStreamId::kHaptic) {
      ++frames;
      EXPECT_EQ(e.text, "frame" + std::to_string(frames));
      EXPECT_EQ(e.e.stamp_ns, frames * 1'000'000);
    } else {
      EXPECT_EQ(e.e.mocap.p_WM.x() * 1'000'000, e.e.stamp_ns);
    }
  return frames;
}

TEST(BagSource, TruncatedBagIsReadUpToTheCutAndTheDamageCounted) {
  TempDir d;
  const int n = 4000;
  // Many small chunks, cut in the middle of the file.
  WriteLongBag(d / "small.bag", n, 4096);
  const int64_t size = fs::file_size(d / "small.bag");
  RejectionLog rej;
  const int64_t frames = ReadTruncated(d / "small.bag", size / 2, &rej);
  // The cut is at half the bytes; the index (a few % of the file) is lost and
  // up to one chunk (≈ 4 KiB ≈ 100 frames) before the cut may be lost.
  EXPECT_GT(frames, n / 2 - 300);
  EXPECT_LT(frames, n / 2 + 100);
  EXPECT_EQ(rej.count("bag_truncated"), 1);
  EXPECT_EQ(rej.total(), 1);

  // One large chunk cut short: the complete records inside it are still read.
  WriteLongBag(d / "one.bag", n, 0);
  const int64_t size1 = fs::file_size(d / "one.bag");
  RejectionLog rej1;
  const int64_t frames1 = ReadTruncated(d / "one.bag", size1 * 3 / 5, &rej1);
  EXPECT_GT(frames1, n / 2);
  EXPECT_LT(frames1, n * 3 / 4);
  EXPECT_EQ(rej1.count("bag_truncated"), 1);

  // Cut inside the bag header: nothing to read, still no crash.
  RejectionLog rej2;
  EXPECT_EQ(ReadTruncated(d / "one.bag", 20, &rej2), 0);
  EXPECT_EQ(rej2.count("bag_truncated"), 1);
}

TEST(BagSource, GarbageInsideAChunkIsSkippedAndTheRestRead) {
  TempDir d;
  const int n = 2000;
  WriteLongBag(d / "g.bag", n, 0);
  // Overwrite 200 bytes at 40 % of the file (inside the one chunk).
  std::fstream f(d / "g.bag", std::ios::in | std::ios::out | std::ios::binary);
  f.seekp(static_cast<std::streamoff>(fs::file_size(d / "g.bag") * 2 / 5));
  f << std::string(200, '\x5a');
  f.close();
  RejectionLog rej;
  const auto events = ReadAll(d / "g.bag", &rej);
  int64_t frames = 0;
  for (const auto& e : events) frames += e.e.stream == LogStreamId::kHaptic;
  // A frame's record is about 60 bytes: the 200 bytes destroy 4 or 5 records
  // (and a pose or none); the rest of the chunk is found again and read.
  EXPECT_GE(frames, n - 8);
  EXPECT_LT(frames, n);
  EXPECT_EQ(rej.count("bag_corrupt"), 1);
  EXPECT_EQ(rej.count("bag_unindexed"), 1);  // The index no longer matches: scanned.
  EXPECT_EQ(rej.count("stamp_out_of_order"), 0);
}

TEST(BagSource, NotABagIsAnErrorAndGarbageAfterTheMagicIsCounted) {
  TempDir d;
  d.Write("junk.bag", std::string(5000, 'x'));
  std::string error;
  EXPECT_FALSE(OpenLog(d / "junk.bag", BagTopics(), &error));
  EXPECT_NE(error.find("junk.bag: not a ROS bag of format 2.0"), std::string::npos)
      << error;
  std::string text = "#ROSBAG V2.0\n";
  std::mt19937 rng(3);
  for (int i = 0; i < 20000; ++i) text += static_cast<char>(rng());
  d.Write("garbage.bag", text);
  RejectionLog rej;
  EXPECT_TRUE(ReadAll(d / "garbage.bag", &rej).empty());
  EXPECT_EQ(rej.total(), 1);
}

}  // namespace
}  // namespace feeler::io
