#include "feeler/io/log_convert.h"

#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>
#include <std_msgs/Float64.h>
#include <std_msgs/Int32MultiArray.h>
#include <std_msgs/String.h>

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "feeler/io/log_writer.h"

namespace feeler::io {
namespace fs = std::filesystem;

namespace {

ros::Time RosTime(int64_t stamp_ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(stamp_ns));
  return t;
}

}  // namespace

int64_t ConvertSummary::total_written() const {
  int64_t n = 0;
  for (int64_t w : written) n += w;
  return n;
}

std::string ConvertSummary::BriefReport() const {
  std::ostringstream s;
  s << "wrote";
  for (int i = 0; i < kNumLogStreams; ++i)
    s << " " << LogStreamName(static_cast<LogStreamId>(i)) << " " << written[i];
  s << "\n";
  if (rejections.total() > 0) {
    s << "rejected " << rejections.total() << ":";
    for (const auto& [reason, n] : rejections.by_reason()) s << " " << reason << " " << n;
    s << "\n";
    for (const std::string& e : rejections.examples()) s << "  " << e << "\n";
  }
  return s.str();
}

bool WriteBag(const LogInfo& log_dir, const std::string& bag_path,
              const BagTopics& topics, ConvertSummary* summary, std::string* error) {
  *summary = ConvertSummary();
  if (!topics.IsValid(error)) return false;
  std::unique_ptr<LogSource> source = OpenLog(log_dir.directory, topics, error);
  if (!source) return false;
  if (source->is_bag()) {
    *error = log_dir.directory + ": expected a log directory, got a bag";
    return false;
  }
  try {
    rosbag::Bag bag(bag_path, rosbag::bagmode::Write);
    bag.setCompression(rosbag::compression::Uncompressed);
    LogEvent e;
    std_msgs::String haptic;
    std_msgs::Int32MultiArray cmd;
    cmd.data.resize(2);
    cmd.layout.data_offset = 0;
    geometry_msgs::PoseStamped pose;
    pose.header.frame_id = "world";
    sensor_msgs::Imu imu;
    imu.header.frame_id = "base_link";
    imu.orientation_covariance[0] = -1;  // REP 145: no orientation estimate.
    std_msgs::Float64 depth;
    uint32_t pose_seq = 0, imu_seq = 0;
    while (source->Next(&e)) {
      const int s = static_cast<int>(e.stream);
      if (e.stamp_ns < 1) {
        ++summary->not_storable;
        summary->rejections.Add("stamp_not_storable", LogStreamName(e.stream), 0, "",
                                "stamp " + std::to_string(e.stamp_ns) +
                                    " is before the first time a bag can hold (1 ns)");
        continue;
      }
      const ros::Time t = RosTime(e.stamp_ns);
      switch (e.stream) {
        case LogStreamId::kHaptic:
          haptic.data.assign(e.haptic.data.data(), e.haptic.data.size());
          bag.write(topics.haptic, t, haptic);
          break;
        case LogStreamId::kMotorCmd:
          cmd.data[0] = e.motor_cmd.ticks1;
          cmd.data[1] = e.motor_cmd.ticks2;
          bag.write(topics.motor_cmd, t, cmd);
          break;
        case LogStreamId::kMocap:
          pose.header.seq = pose_seq++;
          pose.header.stamp = t;
          pose.pose.position.x = e.mocap.p_WM.x();
          pose.pose.position.y = e.mocap.p_WM.y();
          pose.pose.position.z = e.mocap.p_WM.z();
          pose.pose.orientation.x = e.mocap.q_WM.x();
          pose.pose.orientation.y = e.mocap.q_WM.y();
          pose.pose.orientation.z = e.mocap.q_WM.z();
          pose.pose.orientation.w = e.mocap.q_WM.w();
          bag.write(topics.mocap, t, pose);
          break;
        case LogStreamId::kImu:
          imu.header.seq = imu_seq++;
          imu.header.stamp = t;
          imu.angular_velocity.x = e.imu.w_B.x();
          imu.angular_velocity.y = e.imu.w_B.y();
          imu.angular_velocity.z = e.imu.w_B.z();
          imu.linear_acceleration.x = e.imu.a_B.x();
          imu.linear_acceleration.y = e.imu.a_B.y();
          imu.linear_acceleration.z = e.imu.a_B.z();
          bag.write(topics.imu, t, imu);
          break;
        case LogStreamId::kDepth:
          depth.data = e.depth.depth_m;
          bag.write(topics.depth, t, depth);
          break;
      }
      ++summary->written[s];
    }
    bag.close();
  } catch (const std::exception& ex) {
    *error = bag_path + ": cannot write the bag: " + ex.what();
    std::error_code ec;
    fs::remove(bag_path, ec);
    return false;
  }
  summary->rejections.Merge(source->rejections());
  return true;
}

bool WriteLogDirectory(LogSource* source, const std::string& dir, ConvertSummary* summary,
                       std::string* error) {
  *summary = ConvertSummary();
  LogInfo info = source->info();
  info.directory = dir;
  if (info.description.empty() && source->is_bag())
    info.description = "converted from " + fs::path(source->path()).filename().string();
  LogWriter::Streams streams;
  streams.mocap = streams.imu = info.setup == "mission";
  // Numbers are written in their shortest exact form: the conversion loses nothing.
  LogWriter writer(LogWriter::Numbers::kShortest);
  if (!writer.Open(dir, info, streams, error)) return false;
  LogEvent e;
  while (source->Next(&e)) {
    if (!writer.Write(e)) break;
  }
  if (!writer.Close(error)) return false;
  summary->written = writer.written();
  summary->rejections.Merge(source->rejections());
  // The ground truth of the source (truth/ beside a bag, or in the log
  // directory) replaces the output's: a truth/ left from another log would
  // evaluate this one against the wrong wall.
  std::error_code ec;
  const fs::path from = (source->is_bag() ? fs::path(source->path()).parent_path()
                                          : fs::path(source->path())) /
                        "truth";
  const fs::path to = fs::path(dir) / "truth";
  if (fs::exists(from, ec) && fs::exists(to, ec) && fs::equivalent(from, to, ec))
    return true;
  fs::remove_all(to, ec);
  if (ec) {
    *error = to.string() + ": cannot remove the old ground truth (" + ec.message() + ")";
    return false;
  }
  if (fs::is_directory(from, ec)) {
    fs::copy(from, to, fs::copy_options::recursive, ec);
    if (ec) {
      *error = to.string() + ": cannot copy the ground truth (" + ec.message() + ")";
      return false;
    }
  }
  return true;
}

}  // namespace feeler::io
