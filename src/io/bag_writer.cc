// The bag writer of WriteBag (log_convert.h), in the bag module (bag_module.h).
#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>
#include <std_msgs/Float64.h>
#include <std_msgs/Int32MultiArray.h>
#include <std_msgs/String.h>

#include <filesystem>

#include "io/bag_lock.h"
#include "io/bag_source.h"

namespace feeler::io::internal {
namespace fs = std::filesystem;

namespace {

ros::Time RosTime(int64_t stamp_ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(stamp_ns));
  return t;
}

}  // namespace

bool WriteBagEvents(LogSource* source, const std::string& bag_path,
                    const BagTopics& topics, ConvertSummary* summary,
                    std::string* error) {
  try {
    const LockedBag locked = MakeLockedBag();
    rosbag::Bag& bag = *locked;
    OpenLocked(&bag, bag_path, rosbag::bagmode::Write);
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
    CloseLocked(&bag);
  } catch (const std::exception& ex) {
    *error = bag_path + ": cannot write the bag: " + ex.what();
    std::error_code ec;
    fs::remove(bag_path, ec);
    return false;
  }
  return true;
}

}  // namespace feeler::io::internal
