// feeler_node: pipeline::Online on live ROS 1 topics (LOG_FORMAT.md).
//
// Subscribes (names are parameters, defaults of LOG_FORMAT.md):
//   ~topic_haptic  std_msgs/String            stamped with its arrival time
//   ~topic_motor   std_msgs/Int32MultiArray   arrival time
//   ~topic_mocap   geometry_msgs/PoseStamped  header.stamp
//   ~topic_imu     sensor_msgs/Imu            header.stamp
//   ~topic_depth   std_msgs/Float64           arrival time
// Publishes (in the node's namespace):
//   ~contacts  sensor_msgs/PointCloud2, one point per localised frame (placed
//              with the window's pose when ~use_window, Online::
//              LatestWindowContact, the motion capture's until the window has
//              a pose; diagnostics contacts_window_placed and
//              contacts_mocap_placed count them): x y z,
//              cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz (m²), normal_x/y/z,
//              tap, flags (FLOAT64 but tap INT32, flags UINT32); header.stamp
//              is the haptic frame's stamp
//   ~wall      std_msgs/Float64MultiArray [valid, distance_m, normal_x,
//              normal_y, normal_z, heading_rad, contacts] after every frame
//   ~pose      geometry_msgs/PoseWithCovarianceStamped (ROS order x y z, rot
//              x y z), at ~pose_rate_hz
//   ~map       sensor_msgs/PointCloud2, latched, at ~map_rate_hz: the fused
//              cloud (x y z, normal, cov, count)
//   ~markers   visualization_msgs/MarkerArray: the latest contact, the wall
//   /diagnostics diagnostic_msgs/DiagnosticArray at 1 Hz: per stream rate,
//              age and stale/lost/recovered counts; frames rejected and
//              without pose; queue drops; solves and their times; the
//              contact latency (median, p99)
// Service: ~save_map std_srvs/Trigger → map.pcd, surface.ply, map.bt in
// ~map_dir.
// Parameters: ~config (a system YAML, the feeler --config file), ~set (a list
// of "key=value" overrides, as --set), ~frame_id (world), ~use_window (true),
// ~stale_after_s (0.5), ~haptic_stamp_filter (true: see HapticStamp),
// ~latency_csv (optional: every contact's latency).
// The window solve and the map run on Online's worker thread; the callbacks
// run on one spinner thread.
//
// Streams that stop (a lost topic, a publisher restarting) are reported stale
// after ~stale_after_s and recovered when they come back; time going back by
// more than a second (a bag played again) resets the online state (the map is
// kept).
#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <ros/ros.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_msgs/Float64.h>
#include <std_msgs/Float64MultiArray.h>
#include <std_msgs/Int32MultiArray.h>
#include <std_msgs/String.h>
#include <std_srvs/Trigger.h>
#include <visualization_msgs/MarkerArray.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "feeler/config/yaml_config.h"
#include "feeler/pipeline/online.h"

namespace feeler::ros_node {
namespace {

using Clock = std::chrono::steady_clock;

int64_t ToNs(const ros::Time& t) { return static_cast<int64_t>(t.toNSec()); }
ros::Time FromNs(int64_t ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(std::max<int64_t>(ns, 0)));
  return t;
}

// A PointCloud2 layout: named fields of given datatypes, packed.
struct Layout {
  std::vector<sensor_msgs::PointField> fields;
  uint32_t step = 0;
  uint32_t Add(const std::string& name, uint8_t type) {
    sensor_msgs::PointField f;
    f.name = name;
    f.offset = step;
    f.datatype = type;
    f.count = 1;
    fields.push_back(f);
    const uint32_t offset = step;
    step += type == sensor_msgs::PointField::FLOAT64 ? 8 : 4;
    return offset;
  }
};

void InitCloud(const Layout& layout, size_t n, sensor_msgs::PointCloud2* cloud) {
  cloud->height = 1;
  cloud->width = static_cast<uint32_t>(n);
  cloud->fields = layout.fields;
  cloud->is_bigendian = false;
  cloud->point_step = layout.step;
  cloud->row_step = layout.step * cloud->width;
  cloud->is_dense = true;
  cloud->data.resize(cloud->row_step);
}

template <typename T>
void Put(sensor_msgs::PointCloud2* cloud, size_t point, uint32_t offset, T value) {
  std::memcpy(&cloud->data[point * cloud->point_step + offset], &value, sizeof(T));
}

// Arrival statistics of one subscribed stream.
struct Stream {
  std::string name, topic;
  int64_t messages = 0;
  int64_t window_messages = 0;  // since the last diagnostics
  Clock::time_point last_arrival;
  bool stale = false;
  int64_t lost = 0, recovered = 0;
  void Arrived(Clock::time_point now) {
    ++messages;
    ++window_messages;
    last_arrival = now;
    if (stale) {
      stale = false;
      ++recovered;
    }
  }
};

class FeelerNode {
 public:
  bool Init(ros::NodeHandle nh, ros::NodeHandle pnh) {
    nh_ = nh;
    pnh_ = pnh;
    config::SystemConfig system;
    std::string config_path, error;
    pnh.param<std::string>("config", config_path, "");
    if (!config_path.empty() && !config::LoadSystemConfig(config_path, &system, &error)) {
      ROS_FATAL("feeler_node: ~config: %s", error.c_str());
      return false;
    }
    std::vector<std::string> overrides;
    pnh.param("set", overrides, overrides);
    if (!overrides.empty() && !config::ApplyOverrides(overrides, &system, &error)) {
      ROS_FATAL("feeler_node: ~set: %s", error.c_str());
      return false;
    }
    pipeline::Online::Options options = pipeline::Online::Options::FromConfig(system);
    pnh.param("use_window", options.use_window, true);
    pnh.param("carve_free_space", options.carve_free_space, true);
    options.solve_thread = true;
    if (!options.IsValid(&error)) {
      ROS_FATAL("feeler_node: %s", error.c_str());
      return false;
    }
    online_ = std::make_unique<pipeline::Online>(options);

    pnh.param<std::string>("frame_id", frame_id_, "world");
    pnh.param<std::string>("map_dir", map_dir_, "feeler_map");
    pnh.param("stale_after_s", stale_after_s_, 0.5);
    pnh.param("haptic_stamp_filter", haptic_stamp_filter_, true);
    double map_rate_hz = 1.0, pose_rate_hz = 50.0;
    pnh.param("map_rate_hz", map_rate_hz, 1.0);
    pnh.param("pose_rate_hz", pose_rate_hz, 50.0);
    std::string latency_csv;
    pnh.param<std::string>("latency_csv", latency_csv, "");
    if (!latency_csv.empty()) {
      latency_file_ = std::fopen(latency_csv.c_str(), "w");
      if (!latency_file_) {
        ROS_FATAL("feeler_node: ~latency_csv: cannot write %s", latency_csv.c_str());
        return false;
      }
      std::fprintf(latency_file_, "stamp_ns,latency_ns\n");
    }

    streams_[kHaptic].name = "haptic";
    streams_[kMotor].name = "motor";
    streams_[kMocap].name = "mocap";
    streams_[kImu].name = "imu";
    streams_[kDepth].name = "depth";
    pnh.param<std::string>("topic_haptic", streams_[kHaptic].topic, "/data_opencm");
    pnh.param<std::string>("topic_motor", streams_[kMotor].topic, "/motor_position");
    pnh.param<std::string>("topic_mocap", streams_[kMocap].topic,
                           "/qualisys/bluerov2/pose");
    pnh.param<std::string>("topic_imu", streams_[kImu].topic, "/bluerov2/imu");
    pnh.param<std::string>("topic_depth", streams_[kDepth].topic, "/bluerov2/depth");

    // Contact cloud layout.
    for (const char* f : {"x", "y", "z", "cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz",
                          "cov_zz", "normal_x", "normal_y", "normal_z"})
      contact_layout_.Add(f, sensor_msgs::PointField::FLOAT64);
    contact_tap_offset_ = contact_layout_.Add("tap", sensor_msgs::PointField::INT32);
    contact_flags_offset_ = contact_layout_.Add("flags", sensor_msgs::PointField::UINT32);
    for (const char* f : {"x", "y", "z", "normal_x", "normal_y", "normal_z", "cov_xx",
                          "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz"})
      map_layout_.Add(f, sensor_msgs::PointField::FLOAT64);
    map_count_offset_ = map_layout_.Add("count", sensor_msgs::PointField::INT32);
    InitCloud(contact_layout_, 1, &contact_msg_);
    contact_msg_.header.frame_id = frame_id_;
    wall_msg_.data.assign(7, 0.0);

    contacts_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("contacts", 100);
    wall_pub_ = pnh.advertise<std_msgs::Float64MultiArray>("wall", 10);
    pose_pub_ = pnh.advertise<geometry_msgs::PoseWithCovarianceStamped>("pose", 10);
    map_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("map", 1, /*latch=*/true);
    markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("markers", 10);
    diagnostics_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
    save_srv_ = pnh.advertiseService("save_map", &FeelerNode::SaveMap, this);

    const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
    subs_.push_back(
        nh.subscribe(streams_[kHaptic].topic, 200, &FeelerNode::OnHaptic, this, hints));
    subs_.push_back(
        nh.subscribe(streams_[kMotor].topic, 50, &FeelerNode::OnMotor, this, hints));
    subs_.push_back(
        nh.subscribe(streams_[kMocap].topic, 200, &FeelerNode::OnMocap, this, hints));
    subs_.push_back(
        nh.subscribe(streams_[kImu].topic, 400, &FeelerNode::OnImu, this, hints));
    subs_.push_back(
        nh.subscribe(streams_[kDepth].topic, 50, &FeelerNode::OnDepth, this, hints));

    timers_.push_back(
        nh.createWallTimer(ros::WallDuration(1.0 / std::max(map_rate_hz, 1e-3)),
                           &FeelerNode::PublishMap, this));
    timers_.push_back(
        nh.createWallTimer(ros::WallDuration(1.0 / std::max(pose_rate_hz, 1e-3)),
                           &FeelerNode::PublishPose, this));
    timers_.push_back(nh.createWallTimer(ros::WallDuration(1.0),
                                         &FeelerNode::PublishDiagnostics, this));
    latencies_ns_.reserve(1 << 16);
    last_diagnostics_ = Clock::now();
    ROS_INFO("feeler_node: haptic %s, mocap %s, imu %s; publishing in %s",
             streams_[kHaptic].topic.c_str(), streams_[kMocap].topic.c_str(),
             streams_[kImu].topic.c_str(), pnh.getNamespace().c_str());
    return true;
  }

  ~FeelerNode() {
    if (latency_file_) std::fclose(latency_file_);
  }

 private:
  enum { kHaptic, kMotor, kMocap, kImu, kDepth, kStreams };

  // Time going back by more than a second: the streams start over.
  void CheckTime(int64_t stamp_ns) {
    if (newest_ns_ != 0 && stamp_ns + 1'000'000'000 < newest_ns_) {
      ROS_WARN("feeler_node: time went back by %.1f s: resetting the online state",
               (newest_ns_ - stamp_ns) * 1e-9);
      online_->Reset();
      ++time_resets_;
      last_haptic_ns_ = 0;
      newest_ns_ = stamp_ns;
    }
    newest_ns_ = std::max(newest_ns_, stamp_ns);
  }

  void OnHaptic(const std_msgs::String::ConstPtr& msg) {
    const Clock::time_point arrival = Clock::now();
    streams_[kHaptic].Arrived(arrival);
    const int64_t stamp_ns = HapticStamp(ToNs(ros::Time::now()));
    CheckTime(stamp_ns);
    const int64_t before = online_->contact_count();
    const int64_t window_before = online_->window_contact_count();
    if (online_->PushHaptic(stamp_ns, msg->data) == 0) return;
    const contact::ContactState& st = online_->state();
    contact::ContactPoint c;
    if (online_->contact_count() > before && online_->LatestContact(&c)) {
      // With the window, the contact placed with its pose; the motion
      // capture's until the window has one.
      contact::ContactPoint cw;
      if (online_->options().use_window) {
        if (online_->window_contact_count() > window_before &&
            online_->LatestWindowContact(&cw))
          c = cw;
        else
          ++contacts_mocap_placed_;
      }
      PublishContact(c);
      const int64_t latency_ns =
          std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - arrival)
              .count();
      if (latencies_ns_.size() < latencies_ns_.capacity())
        latencies_ns_.push_back(latency_ns);
      window_latencies_ns_.push_back(latency_ns);
      if (latency_file_)
        std::fprintf(latency_file_, "%lld,%lld\n", static_cast<long long>(c.stamp_ns),
                     static_cast<long long>(latency_ns));
    }
    const contact::WallEstimate& w = st.wall;
    wall_msg_.data[0] = w.valid ? 1.0 : 0.0;
    wall_msg_.data[1] = w.distance_m;
    wall_msg_.data[2] = w.normal_W.x();
    wall_msg_.data[3] = w.normal_W.y();
    wall_msg_.data[4] = w.normal_W.z();
    wall_msg_.data[5] = w.heading_rad;
    wall_msg_.data[6] = w.contacts;
    wall_pub_.publish(wall_msg_);
  }

  // std_msgs/String has no header: a frame is stamped at its arrival. The
  // ROS clock seen in a callback is late by the callbacks queued before it
  // (and, on `rosbag play --clock`, quantised to the clock's rate), so frames
  // that queued up would get nearly equal stamps, and the detector's rate
  // filters would see jumps. The board sends at a fixed rate: the stamp is
  // the arrival time filtered by a second-order loop on that rate (gain
  // 0.1 on the phase, 0.01 on the period), re-synchronised after a gap or a
  // jump of more than 3 periods.
  int64_t HapticStamp(int64_t arrival_ns) {
    if (!haptic_stamp_filter_) return arrival_ns;
    const double nominal_ns = 1e9 / online_->options().system.sensors.ft.rate_hz;
    if (last_haptic_ns_ == 0) {
      haptic_period_ns_ = nominal_ns;
      last_haptic_ns_ = arrival_ns;
      return arrival_ns;
    }
    const double predicted_ns = last_haptic_ns_ + haptic_period_ns_;
    const double error_ns = arrival_ns - predicted_ns;
    if (std::abs(error_ns) > 3.0 * haptic_period_ns_) {
      ++haptic_resyncs_;
      haptic_period_ns_ = nominal_ns;
      last_haptic_ns_ = arrival_ns;
      return arrival_ns;
    }
    haptic_period_ns_ = std::clamp(haptic_period_ns_ + 0.01 * error_ns, 0.5 * nominal_ns,
                                   2.0 * nominal_ns);
    last_haptic_ns_ = static_cast<int64_t>(std::llround(predicted_ns + 0.1 * error_ns));
    return last_haptic_ns_;
  }

  void PublishContact(const contact::ContactPoint& c) {
    contact_msg_.header.stamp = FromNs(c.stamp_ns);
    const double v[12] = {c.p_WC.x(),    c.p_WC.y(),     c.p_WC.z(),     c.cov_W(0, 0),
                          c.cov_W(0, 1), c.cov_W(0, 2),  c.cov_W(1, 1),  c.cov_W(1, 2),
                          c.cov_W(2, 2), c.normal_W.x(), c.normal_W.y(), c.normal_W.z()};
    for (int i = 0; i < 12; ++i) Put(&contact_msg_, 0, 8 * i, v[i]);
    Put<int32_t>(&contact_msg_, 0, contact_tap_offset_, c.tap);
    Put<uint32_t>(&contact_msg_, 0, contact_flags_offset_, c.flags);
    contacts_pub_.publish(contact_msg_);
  }

  void OnMotor(const std_msgs::Int32MultiArray::ConstPtr& msg) {
    streams_[kMotor].Arrived(Clock::now());
    if (msg->data.size() != 2) {
      ++bad_messages_;
      return;
    }
    online_->PushMotorCommand(ToNs(ros::Time::now()), msg->data[0], msg->data[1]);
  }

  void OnMocap(const geometry_msgs::PoseStamped::ConstPtr& msg) {
    streams_[kMocap].Arrived(Clock::now());
    const auto& p = msg->pose.position;
    const auto& q = msg->pose.orientation;
    const Eigen::Quaterniond q_WM(q.w, q.x, q.y, q.z);
    if (!(std::abs(q_WM.norm() - 1.0) < 1e-3) || !std::isfinite(p.x + p.y + p.z)) {
      ++bad_messages_;
      return;
    }
    CheckTime(ToNs(msg->header.stamp));
    online_->PushMocap(ToNs(msg->header.stamp), Eigen::Vector3d(p.x, p.y, p.z),
                       q_WM.normalized());
  }

  void OnImu(const sensor_msgs::Imu::ConstPtr& msg) {
    streams_[kImu].Arrived(Clock::now());
    estimation::ImuSample s;
    s.stamp_ns = ToNs(msg->header.stamp);
    s.w_B_rad_s << msg->angular_velocity.x, msg->angular_velocity.y,
        msg->angular_velocity.z;
    s.f_B_m_s2 << msg->linear_acceleration.x, msg->linear_acceleration.y,
        msg->linear_acceleration.z;
    CheckTime(s.stamp_ns);
    online_->PushImu(s);
  }

  void OnDepth(const std_msgs::Float64::ConstPtr& msg) {
    streams_[kDepth].Arrived(Clock::now());
    online_->PushDepth(ToNs(ros::Time::now()), msg->data);
  }

  void PublishPose(const ros::WallTimerEvent&) {
    const pipeline::Online::Pose pose = online_->LatestPose();
    if (!pose.valid) return;
    geometry_msgs::PoseWithCovarianceStamped m;
    m.header.stamp = FromNs(pose.stamp_ns);
    m.header.frame_id = frame_id_;
    const Eigen::Vector3d p = pose.X_WB.translation();
    const Eigen::Quaterniond q(pose.X_WB.rotation());
    m.pose.pose.position.x = p.x();
    m.pose.pose.position.y = p.y();
    m.pose.pose.position.z = p.z();
    m.pose.pose.orientation.w = q.w();
    m.pose.pose.orientation.x = q.x();
    m.pose.pose.orientation.y = q.y();
    m.pose.pose.orientation.z = q.z();
    // Ours is (φ, δp); ROS's row-major 6×6 is (x, y, z, rot x, rot y, rot z).
    const int order[6] = {3, 4, 5, 0, 1, 2};
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j)
        m.pose.covariance[6 * i + j] = pose.cov(order[i], order[j]);
    pose_pub_.publish(m);

    visualization_msgs::MarkerArray markers;
    contact::ContactPoint c;
    if (online_->LatestContact(&c)) {
      visualization_msgs::Marker mk;
      mk.header.frame_id = frame_id_;
      mk.header.stamp = FromNs(c.stamp_ns);
      mk.ns = "contact";
      mk.type = visualization_msgs::Marker::SPHERE;
      mk.pose.position.x = c.p_WC.x();
      mk.pose.position.y = c.p_WC.y();
      mk.pose.position.z = c.p_WC.z();
      mk.pose.orientation.w = 1.0;
      // The 3σ extent along the axes.
      mk.scale.x = std::max(6 * std::sqrt(c.cov_W(0, 0)), 0.005);
      mk.scale.y = std::max(6 * std::sqrt(c.cov_W(1, 1)), 0.005);
      mk.scale.z = std::max(6 * std::sqrt(c.cov_W(2, 2)), 0.005);
      mk.color.r = 1.0;
      mk.color.a = 0.9;
      markers.markers.push_back(mk);
    }
    const contact::WallEstimate w = online_->Wall();
    if (w.valid) {
      visualization_msgs::Marker mk;
      mk.header.frame_id = frame_id_;
      mk.header.stamp = m.header.stamp;
      mk.ns = "wall";
      mk.type = visualization_msgs::Marker::ARROW;
      // From the body towards the wall along −n, of length the distance.
      geometry_msgs::Point a, b;
      a.x = p.x();
      a.y = p.y();
      a.z = p.z();
      b.x = p.x() - w.distance_m * w.normal_W.x();
      b.y = p.y() - w.distance_m * w.normal_W.y();
      b.z = p.z() - w.distance_m * w.normal_W.z();
      mk.points = {a, b};
      mk.pose.orientation.w = 1.0;
      mk.scale.x = 0.01;
      mk.scale.y = 0.02;
      mk.color.g = 1.0;
      mk.color.a = 0.9;
      markers.markers.push_back(mk);
    }
    if (!markers.markers.empty()) markers_pub_.publish(markers);
  }

  void PublishMap(const ros::WallTimerEvent&) {
    const std::vector<mapping::FusedPoint> points = online_->MapSnapshot();
    sensor_msgs::PointCloud2 cloud;
    cloud.header.frame_id = frame_id_;
    cloud.header.stamp = FromNs(newest_ns_);
    InitCloud(map_layout_, points.size(), &cloud);
    for (size_t i = 0; i < points.size(); ++i) {
      const mapping::FusedPoint& f = points[i];
      const double v[12] = {f.p_W.x(),      f.p_W.y(),      f.p_W.z(),     f.normal_W.x(),
                            f.normal_W.y(), f.normal_W.z(), f.cov_W(0, 0), f.cov_W(0, 1),
                            f.cov_W(0, 2),  f.cov_W(1, 1),  f.cov_W(1, 2), f.cov_W(2, 2)};
      for (int k = 0; k < 12; ++k) Put(&cloud, i, 8 * k, v[k]);
      Put<int32_t>(&cloud, i, map_count_offset_, f.count);
    }
    map_pub_.publish(cloud);
  }

  static double Percentile(std::vector<int64_t> v, double q) {
    if (v.empty()) return NAN;
    const size_t k =
        std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return static_cast<double>(v[k]);
  }

  void PublishDiagnostics(const ros::WallTimerEvent&) {
    const Clock::time_point now = Clock::now();
    const double span_s = std::chrono::duration<double>(now - last_diagnostics_).count();
    last_diagnostics_ = now;
    diagnostic_msgs::DiagnosticArray array;
    array.header.stamp = ros::Time::now();
    diagnostic_msgs::DiagnosticStatus st;
    st.name = "feeler_node: streams";
    st.hardware_id = "feeler";
    st.level = diagnostic_msgs::DiagnosticStatus::OK;
    std::string stale_names;
    auto kv = [&st](const std::string& k, const std::string& v) {
      diagnostic_msgs::KeyValue p;
      p.key = k;
      p.value = v;
      st.values.push_back(p);
    };
    for (Stream& s : streams_) {
      const double age_s =
          s.messages ? std::chrono::duration<double>(now - s.last_arrival).count()
                     : INFINITY;
      if (s.messages > 0 && !s.stale && age_s > stale_after_s_) {
        s.stale = true;
        ++s.lost;
        ROS_WARN("feeler_node: %s (%s) stale: no message for %.1f s", s.name.c_str(),
                 s.topic.c_str(), age_s);
      }
      if (s.stale) stale_names += (stale_names.empty() ? "" : ", ") + s.name;
      kv(s.name + ".topic", s.topic);
      kv(s.name + ".rate_hz", std::to_string(s.window_messages / std::max(span_s, 1e-3)));
      kv(s.name + ".messages", std::to_string(s.messages));
      kv(s.name + ".age_s", std::to_string(age_s));
      kv(s.name + ".stale", s.stale ? "true" : "false");
      kv(s.name + ".lost", std::to_string(s.lost));
      kv(s.name + ".recovered", std::to_string(s.recovered));
      s.window_messages = 0;
    }
    const pipeline::Online::Stats o = online_->stats();
    kv("frames", std::to_string(o.haptic_frames));
    kv("frames_rejected", std::to_string(o.haptic_rejected));
    kv("samples", std::to_string(o.samples));
    kv("samples_without_pose", std::to_string(o.no_pose));
    kv("samples_extrapolated", std::to_string(o.extrapolated));
    kv("contacts", std::to_string(o.contacts));
    kv("contacts_window_placed", std::to_string(o.window_contacts));
    kv("contacts_mocap_placed", std::to_string(contacts_mocap_placed_));
    kv("mocap_rejected", std::to_string(o.mocap_rejected));
    kv("bad_messages", std::to_string(bad_messages_));
    kv("queue_dropped", std::to_string(o.queue_dropped));
    kv("solves", std::to_string(o.solves));
    kv("solve_failures", std::to_string(o.solve_failures));
    kv("solve_last_ms", std::to_string(1e3 * o.last_solve_s));
    kv("solve_max_ms", std::to_string(1e3 * o.max_solve_s));
    kv("solve_mean_ms",
       std::to_string(o.solves ? 1e3 * o.total_solve_s / std::max<int64_t>(o.solves, 1)
                               : 0.0));
    kv("map_points", std::to_string(o.map_points));
    kv("time_resets", std::to_string(time_resets_));
    kv("haptic_stamp_resyncs", std::to_string(haptic_resyncs_));
    kv("contact_latency_median_us",
       std::to_string(1e-3 * Percentile(window_latencies_ns_, 0.5)));
    kv("contact_latency_p99_us",
       std::to_string(1e-3 * Percentile(window_latencies_ns_, 0.99)));
    kv("contact_latency_all_median_us",
       std::to_string(1e-3 * Percentile(latencies_ns_, 0.5)));
    kv("contact_latency_all_p99_us",
       std::to_string(1e-3 * Percentile(latencies_ns_, 0.99)));
    window_latencies_ns_.clear();
    if (!stale_names.empty()) {
      st.level = diagnostic_msgs::DiagnosticStatus::WARN;
      st.message = "stale: " + stale_names;
    } else if (o.haptic_frames == 0) {
      st.level = diagnostic_msgs::DiagnosticStatus::WARN;
      st.message = "no haptic frame yet";
    } else {
      st.message = "ok";
    }
    array.status.push_back(st);
    diagnostics_pub_.publish(array);
    if (latency_file_) std::fflush(latency_file_);
  }

  bool SaveMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
    std::string error;
    res.success = online_->WriteMap(map_dir_, &error);
    res.message = res.success ? map_dir_ + "/map.pcd, " + map_dir_ + "/map.bt" : error;
    return true;
  }

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<pipeline::Online> online_;
  std::string frame_id_, map_dir_;
  double stale_after_s_ = 0.5;
  Stream streams_[kStreams];
  std::vector<ros::Subscriber> subs_;
  std::vector<ros::WallTimer> timers_;
  ros::Publisher contacts_pub_, wall_pub_, pose_pub_, map_pub_, markers_pub_,
      diagnostics_pub_;
  ros::ServiceServer save_srv_;
  Layout contact_layout_, map_layout_;
  uint32_t contact_tap_offset_ = 0, contact_flags_offset_ = 0, map_count_offset_ = 0;
  sensor_msgs::PointCloud2 contact_msg_;
  std_msgs::Float64MultiArray wall_msg_;
  int64_t newest_ns_ = 0;
  bool haptic_stamp_filter_ = true;
  int64_t last_haptic_ns_ = 0, haptic_resyncs_ = 0;
  double haptic_period_ns_ = 0.0;
  int64_t time_resets_ = 0, bad_messages_ = 0;
  std::vector<int64_t> latencies_ns_, window_latencies_ns_;
  std::FILE* latency_file_ = nullptr;
  Clock::time_point last_diagnostics_;
  // Contacts published with the motion-capture pose while the window had none.
  int64_t contacts_mocap_placed_ = 0;
};

}  // namespace
}  // namespace feeler::ros_node

int main(int argc, char** argv) {
  ros::init(argc, argv, "feeler_node");
  ros::NodeHandle nh, pnh("~");
  feeler::ros_node::FeelerNode node;
  if (!node.Init(nh, pnh)) return 2;
  ros::spin();
  return 0;
}
