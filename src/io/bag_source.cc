// The bag reader: rosbag's indexed View when the bag has an index, otherwise a
// record-by-record scan of the file (ROS bag format 2.0) that keeps what is
// readable. Both feed the same decoding and reorder buffer.
#include "io/bag_source.h"

#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/Imu.h>
#include <std_msgs/Float64.h>
#include <std_msgs/Int32MultiArray.h>
#include <std_msgs/String.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <queue>
#include <set>
#include <vector>

#include "io/bag_lock.h"
#include "io/bag_records.h"

namespace feeler::io::internal {
namespace {
namespace fs = std::filesystem;

// Bound of the reorder buffer (events), for header stamps far ahead of the
// record time: past it the oldest event is returned anyway.
constexpr size_t kMaxPending = size_t{1} << 20;
constexpr int64_t kMaxWatermarkStepNs = kBagReorderWindowNs;

template <typename M>
std::string DataType() {
  return ros::message_traits::datatype<M>();
}
template <typename M>
std::string Md5() {
  return ros::message_traits::md5sum<M>();
}

// Checks that the length fields inside a serialised message fit the message,
// so that deserialising cannot allocate more than the message holds.
class LayoutCheck {
 public:
  LayoutCheck(const uint8_t* p, size_t n) : p_(p), n_(n) {}
  bool Skip(size_t k) {
    if (k > n_ - i_) return false;
    i_ += k;
    return true;
  }
  bool U32(uint32_t* v) {
    if (n_ - i_ < 4) return false;
    std::memcpy(v, p_ + i_, 4);
    i_ += 4;
    return true;
  }
  bool String() {
    uint32_t len = 0;
    return U32(&len) && Skip(len);
  }
  bool Header() { return Skip(12) && String(); }
  bool Done() const { return i_ == n_; }

 private:
  const uint8_t* p_;
  size_t n_, i_ = 0;
};

bool LayoutFits(LogStreamId stream, const uint8_t* p, size_t n) {
  LayoutCheck c(p, n);
  switch (stream) {
    case LogStreamId::kHaptic:
      return c.String() && c.Done();
    case LogStreamId::kMotorCmd: {
      uint32_t dims = 0, values = 0;
      if (!c.U32(&dims)) return false;
      for (uint32_t i = 0; i < dims; ++i)
        if (!c.String() || !c.Skip(8)) return false;
      return c.Skip(4) && c.U32(&values) && values <= n / 4 &&
             c.Skip(4 * size_t{values}) && c.Done();
    }
    case LogStreamId::kMocap:
      return c.Header() && c.Skip(56) && c.Done();
    case LogStreamId::kImu:
      return c.Header() && c.Skip(32 + 72 + 24 + 72 + 24 + 72) && c.Done();
    case LogStreamId::kDepth:
      return c.Skip(8) && c.Done();
  }
  return false;
}

struct Pending {
  LogEvent event;
  std::string text;   ///< Owns the haptic frame text.
  int64_t index = 0;  ///< 1-based index on its topic.
  int64_t seq = 0;
};
struct PendingLater {
  bool operator()(const Pending& a, const Pending& b) const {
    if (a.event.stamp_ns != b.event.stamp_ns) return a.event.stamp_ns > b.event.stamp_ns;
    if (a.event.stream != b.event.stream) return a.event.stream > b.event.stream;
    return a.seq > b.seq;
  }
};

class BagSource final : public LogSource {
 public:
  explicit BagSource(const std::string& path)
      : LogSource(path, true), name_(fs::path(path).filename().string()) {}

  bool Open(const LogInfo& info, const BagTopics& topics, std::string* error) {
    info_ = info;
    const std::string* names[] = {&topics.haptic, &topics.motor_cmd, &topics.mocap,
                                  &topics.imu, &topics.depth};
    for (int i = 0; i < kNumLogStreams; ++i) topic_stream_[*names[i]] = i;
    types_[0] = {DataType<std_msgs::String>(), Md5<std_msgs::String>()};
    types_[1] = {DataType<std_msgs::Int32MultiArray>(), Md5<std_msgs::Int32MultiArray>()};
    types_[2] = {DataType<geometry_msgs::PoseStamped>(),
                 Md5<geometry_msgs::PoseStamped>()};
    types_[3] = {DataType<sensor_msgs::Imu>(), Md5<sensor_msgs::Imu>()};
    types_[4] = {DataType<std_msgs::Float64>(), Md5<std_msgs::Float64>()};
    for (const std::string* name : names) topic_names_.push_back(*name);
    std::error_code ec;
    if (fs::file_size(path(), ec) < kBagMagicLen || ec) {
      *error = path() + ": not a ROS bag (file too short)";
      return false;
    }
    int64_t bad_at = 0;
    BagValidator validator;
    if (!validator.Check(path(), &open_error_, &bad_at)) {
      open_error_ += " at byte " + std::to_string(bad_at);
      scan_compressed_ = validator.compressed();
      return OpenScanner(error);
    }
    try {
      bag_ = MakeLockedBag();
      OpenLocked(bag_.get(), path(), rosbag::bagmode::Read);
      view_ = std::make_unique<rosbag::View>(*bag_);
      view_size_ = view_->size();
      it_ = view_->begin();
      return true;
    } catch (const std::exception& e) {
      // No usable index: a truncated or unfinished recording. Scan it.
      open_error_ = e.what();
      view_.reset();
      try {
        if (bag_) CloseLocked(bag_.get());
      } catch (const std::exception&) {
      }
      bag_.reset();
    }
    return OpenScanner(error);
  }

  bool OpenScanner(std::string* error) {
    scanner_ = std::make_unique<BagScanner>();
    return scanner_->Open(path(), error);
  }

  bool Next(LogEvent* event) override {
    while (true) {
      if (!pending_.empty() &&
          (input_done_ || pending_.size() > kMaxPending ||
           pending_.top().event.stamp_ns + kBagReorderWindowNs < watermark_ns_)) {
        current_ = pending_.top();
        pending_.pop();
        const int s = static_cast<int>(current_.event.stream);
        if (has_emitted_[s] && current_.event.stamp_ns == last_emitted_ns_[s]) {
          rejections_.Add("duplicate_stamp", Where(s), current_.index, "",
                          "stamp " + std::to_string(current_.event.stamp_ns) +
                              " repeats the previous message's");
          continue;
        }
        has_emitted_[s] = true;
        last_emitted_ns_[s] = current_.event.stamp_ns;
        last_emitted_any_ns_ = current_.event.stamp_ns;
        emitted_any_ = true;
        *event = current_.event;
        if (event->stream == LogStreamId::kHaptic) event->haptic.data = current_.text;
        ++counts_[s];
        return true;
      }
      if (input_done_) return false;
      ReadOne();
    }
  }

  double progress() const override {
    if (input_done_) return 1.0;
    if (view_) return view_size_ ? static_cast<double>(read_) / view_size_ : 1.0;
    if (scanner_ && scanner_->file_size() > 0)
      return static_cast<double>(scanner_->offset()) / scanner_->file_size();
    return 1.0;
  }

 private:
  struct TypeInfo {
    std::string datatype, md5;
  };

  std::string Where(int stream) const { return name_ + ":" + topic_names_[stream]; }

  // Reads one message from the bag into the reorder buffer (or counts it).
  void ReadOne() {
    RawMessage raw;
    if (view_) {
      try {
        if (it_ == view_->end()) {
          input_done_ = true;
          return;
        }
        const rosbag::MessageInstance& m = *it_;
        ++read_;
        if (!topic_stream_.count(m.getTopic())) {  // Not a topic of the log.
          ++it_;
          return;
        }
        raw.topic = &m.getTopic();
        raw.datatype = &m.getDataType();
        raw.md5 = &m.getMD5Sum();
        raw.record_ns = static_cast<int64_t>(m.getTime().toNSec());
        raw.size = m.size();
        buffer_.resize(raw.size);
        ros::serialization::OStream os(buffer_.data(), raw.size);
        m.write(os);
        raw.data = buffer_.data();
        Consume(raw);
        ++it_;
      } catch (const std::exception& e) {
        rejections_.Add("bag_corrupt", name_, 0, "",
                        std::string("stopped reading after message ") +
                            std::to_string(read_) + ": " + e.what());
        input_done_ = true;
      }
      return;
    }
    const bool got = scanner_->Next(&raw);
    for (const std::string& d : scanner_->TakeDamage())
      rejections_.Add("bag_corrupt", name_, 0, "", d);
    if (got) {
      Consume(raw);
      return;
    }
    input_done_ = true;
    const std::string at = " at byte " + std::to_string(scanner_->cut_at()) + " of " +
                           std::to_string(scanner_->file_size());
    if (scanner_->truncated())
      rejections_.Add(
          "bag_truncated", name_, 0, "",
          "file ends inside a record" + at + "; the messages before it were read");
    else if (scanner_->corrupt())
      rejections_.Add("bag_corrupt", name_, 0, "",
                      "unreadable record header" + at + "; stopped there");
    else if (!scan_compressed_)
      rejections_.Add("bag_unindexed", name_, 0, "",
                      "index not usable (" + open_error_ + "); all records were scanned");
    if (scanner_->compressed_chunks() > 0)
      rejections_.Add(
          "bag_chunk_lost", name_, 0, "",
          std::to_string(scanner_->compressed_chunks()) +
              " compressed chunks do not decompress; their messages are lost");
  }

  template <typename M>
  bool Deserialize(const RawMessage& raw, int s, int64_t index, M* msg) {
    if (!LayoutFits(static_cast<LogStreamId>(s), raw.data, raw.size)) {
      rejections_.Add("bad_message", Where(s), index, "",
                      "length fields do not fit the message's " +
                          std::to_string(raw.size) + " bytes");
      return false;
    }
    try {
      ros::serialization::IStream is(raw.data, raw.size);
      ros::serialization::deserialize(is, *msg);
      if (is.getLength() != 0) {
        rejections_.Add(
            "bad_message", Where(s), index, "",
            std::to_string(is.getLength()) + " bytes left over after the message");
        return false;
      }
      return true;
    } catch (const std::exception& e) {
      rejections_.Add("bad_message", Where(s), index, "",
                      std::string("does not deserialise: ") + e.what());
      return false;
    }
  }

  bool Finite(std::initializer_list<double> v, int s, int64_t index, const char* field) {
    for (double x : v)
      if (!std::isfinite(x)) {
        rejections_.Add("bad_number", Where(s), index, field,
                        std::to_string(x) + " is not a finite number");
        return false;
      }
    return true;
  }

  void Consume(const RawMessage& raw) {
    // A record time far ahead (a corrupted field) moves the watermark by at
    // most kMaxWatermarkStepNs, so it cannot push every later message out.
    if (raw.record_ns > watermark_ns_)
      watermark_ns_ = have_watermark_
                          ? std::min(raw.record_ns, watermark_ns_ + kMaxWatermarkStepNs)
                          : raw.record_ns;
    have_watermark_ = true;
    auto it = topic_stream_.find(*raw.topic);
    if (it == topic_stream_.end()) return;  // Another topic: not part of the log.
    const int s = it->second;
    const int64_t index = ++topic_index_[s];
    if (*raw.datatype != types_[s].datatype ||
        (*raw.md5 != "*" && *raw.md5 != types_[s].md5)) {
      rejections_.Add(
          "wrong_message_type", Where(s), index, "",
          "type " + *raw.datatype + ", expected " + types_[s].datatype +
              (*raw.datatype == types_[s].datatype ? " (md5sum differs)" : ""));
      return;
    }
    Pending p;
    p.seq = seq_++;
    p.index = index;
    LogEvent& e = p.event;
    e.stream = static_cast<LogStreamId>(s);
    switch (e.stream) {
      case LogStreamId::kHaptic: {
        std_msgs::String m;
        if (!Deserialize(raw, s, index, &m)) return;
        if (m.data.find_first_of(",\r\n") != std::string::npos) {
          rejections_.Add("bad_frame_text", Where(s), index, "data",
                          "frame text holds a comma or a line break");
          return;
        }
        p.text = std::move(m.data);
        e.stamp_ns = raw.record_ns;
        e.haptic.stamp_ns = e.stamp_ns;
        e.haptic.line = index;
        break;
      }
      case LogStreamId::kMotorCmd: {
        std_msgs::Int32MultiArray m;
        if (!Deserialize(raw, s, index, &m)) return;
        if (m.data.size() != 2) {
          rejections_.Add(
              "bad_array_length", Where(s), index, "data",
              std::to_string(m.data.size()) + " values, expected 2 (ticks1, ticks2)");
          return;
        }
        for (int i = 0; i < 2; ++i)
          if (m.data[i] < -100000 || m.data[i] > 100000) {
            rejections_.Add("bad_number", Where(s), index, i ? "ticks2" : "ticks1",
                            std::to_string(m.data[i]) + " is not a tick count");
            return;
          }
        e.stamp_ns = raw.record_ns;
        e.motor_cmd = {e.stamp_ns, m.data[0], m.data[1]};
        break;
      }
      case LogStreamId::kMocap: {
        geometry_msgs::PoseStamped m;
        if (!Deserialize(raw, s, index, &m)) return;
        const auto& pos = m.pose.position;
        const auto& ori = m.pose.orientation;
        if (!Finite({pos.x, pos.y, pos.z}, s, index, "pose.position") ||
            !Finite({ori.x, ori.y, ori.z, ori.w}, s, index, "pose.orientation"))
          return;
        const Eigen::Quaterniond q(ori.w, ori.x, ori.y, ori.z);
        if (std::abs(q.norm() - 1.0) > 1e-2) {
          rejections_.Add("bad_quaternion", Where(s), index, "pose.orientation",
                          "norm " + std::to_string(q.norm()) + " is not 1");
          return;
        }
        if (!HeaderStamp(m.header.stamp, s, index, &e.stamp_ns)) return;
        e.mocap.stamp_ns = e.stamp_ns;
        e.mocap.p_WM = Eigen::Vector3d(pos.x, pos.y, pos.z);
        e.mocap.q_WM = q.normalized();
        break;
      }
      case LogStreamId::kImu: {
        sensor_msgs::Imu m;
        if (!Deserialize(raw, s, index, &m)) return;
        const auto& w = m.angular_velocity;
        const auto& a = m.linear_acceleration;
        if (!Finite({w.x, w.y, w.z}, s, index, "angular_velocity") ||
            !Finite({a.x, a.y, a.z}, s, index, "linear_acceleration"))
          return;
        if (!HeaderStamp(m.header.stamp, s, index, &e.stamp_ns)) return;
        e.imu.stamp_ns = e.stamp_ns;
        e.imu.w_B = Eigen::Vector3d(w.x, w.y, w.z);
        e.imu.a_B = Eigen::Vector3d(a.x, a.y, a.z);
        break;
      }
      case LogStreamId::kDepth: {
        std_msgs::Float64 m;
        if (!Deserialize(raw, s, index, &m)) return;
        if (!Finite({m.data}, s, index, "data")) return;
        e.stamp_ns = raw.record_ns;
        e.depth = {e.stamp_ns, m.data};
        break;
      }
    }
    if (emitted_any_ && e.stamp_ns < last_emitted_any_ns_) {
      rejections_.Add("stamp_out_of_order", Where(s), index, "",
                      "stamp " + std::to_string(e.stamp_ns) +
                          " is more than the reorder window (" +
                          std::to_string(kBagReorderWindowNs / 1'000'000) +
                          " ms) before messages already read");
      return;
    }
    pending_.push(std::move(p));
  }

  bool HeaderStamp(const ros::Time& t, int s, int64_t index, int64_t* stamp_ns) {
    if (t.sec == 0 && t.nsec == 0) {
      rejections_.Add("bad_stamp", Where(s), index, "header.stamp", "stamp is 0 (unset)");
      return false;
    }
    *stamp_ns = static_cast<int64_t>(t.toNSec());
    return true;
  }

  std::string name_;
  std::map<std::string, int> topic_stream_;
  std::vector<std::string> topic_names_;
  TypeInfo types_[kNumLogStreams];
  LockedBag bag_;  ///< Before the view, which refers to it.
  std::unique_ptr<rosbag::View> view_;
  rosbag::View::iterator it_;
  uint32_t view_size_ = 0;
  int64_t read_ = 0;
  std::string open_error_;
  std::unique_ptr<BagScanner> scanner_;
  bool scan_compressed_ = false;  ///< A compressed bag: scanned by choice, not damage.
  std::vector<uint8_t> buffer_;
  int64_t topic_index_[kNumLogStreams] = {};
  std::priority_queue<Pending, std::vector<Pending>, PendingLater> pending_;
  Pending current_;
  int64_t seq_ = 0;
  int64_t watermark_ns_ = 0;
  bool have_watermark_ = false;
  bool input_done_ = false;
  bool has_emitted_[kNumLogStreams] = {};
  int64_t last_emitted_ns_[kNumLogStreams] = {};
  int64_t last_emitted_any_ns_ = 0;
  bool emitted_any_ = false;
};

}  // namespace

std::unique_ptr<LogSource> OpenBagSource(const std::string& path, const LogInfo& info,
                                         const BagTopics& topics, std::string* error) {
  auto source = std::make_unique<BagSource>(path);
  if (!source->Open(info, topics, error)) return nullptr;
  return source;
}

}  // namespace feeler::io::internal
