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

namespace feeler::io::internal {
namespace {
namespace fs = std::filesystem;

constexpr char kBagMagic[] = "#ROSBAG V2.0\n";
constexpr size_t kBagMagicLen = 13;
constexpr uint32_t kMaxHeaderBytes = 1u << 20;
constexpr uint32_t kMaxDataBytes = 256u << 20;
constexpr uint8_t kOpMessageData = 0x02;
constexpr uint8_t kOpChunk = 0x05;
constexpr uint8_t kOpConnection = 0x07;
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

// A message as stored: its connection's type and the serialised bytes.
struct RawMessage {
  const std::string* topic = nullptr;
  const std::string* datatype = nullptr;
  const std::string* md5 = nullptr;
  int64_t record_ns = 0;
  uint8_t* data = nullptr;
  uint32_t size = 0;
};

using Fields = std::map<std::string, std::string>;

// "len name=value" fields of a record header or connection header.
bool ParseFields(const uint8_t* p, size_t n, Fields* fields) {
  fields->clear();
  size_t i = 0;
  while (i < n) {
    if (n - i < 4) return false;
    uint32_t len;
    std::memcpy(&len, p + i, 4);
    i += 4;
    if (len > n - i) return false;
    const char* f = reinterpret_cast<const char*>(p + i);
    const void* eq = std::memchr(f, '=', len);
    if (!eq) return false;
    const size_t k = static_cast<const char*>(eq) - f;
    (*fields)[std::string(f, k)] = std::string(f + k + 1, len - k - 1);
    i += len;
  }
  return true;
}

template <typename T>
bool FieldAs(const Fields& fields, const char* name, T* v) {
  auto it = fields.find(name);
  if (it == fields.end() || it->second.size() != sizeof(T)) return false;
  std::memcpy(v, it->second.data(), sizeof(T));
  return true;
}

// Scans a bag file record by record, without its index (format 2.0: records
// are `u32 header_len, header, u32 data_len, data`; chunks hold connection and
// message records). Only uncompressed chunks can be read this way.
class BagScanner {
 public:
  ~BagScanner() {
    if (file_) std::fclose(file_);
  }
  bool Open(const std::string& path, std::string* error) {
    file_ = std::fopen(path.c_str(), "rb");
    std::error_code ec;
    file_size_ = static_cast<int64_t>(fs::file_size(path, ec));
    char magic[kBagMagicLen];
    if (!file_ || std::fread(magic, 1, kBagMagicLen, file_) != kBagMagicLen ||
        std::memcmp(magic, kBagMagic, kBagMagicLen) != 0) {
      *error = path + ": not a ROS bag of format 2.0";
      return false;
    }
    offset_ = kBagMagicLen;
    return true;
  }

  /// Next message record; false at the end or at damage (see damage()).
  bool Next(RawMessage* msg) {
    while (true) {
      if (chunk_pos_ < chunk_.size() || chunk_cut_) {
        if (NextInChunk(msg)) return true;
        continue;
      }
      if (stopped_) return false;
      uint32_t header_len = 0, data_len = 0;
      const int64_t record_start = offset_;
      const size_t got = Read(&header_len, 4);
      if (got == 0) return false;  // Clean end of file.
      if (got < 4 || header_len > kMaxHeaderBytes) return Stop(record_start, got < 4);
      header_.resize(header_len);
      if (Read(header_.data(), header_len) < header_len) return Stop(record_start, true);
      if (Read(&data_len, 4) < 4) return Stop(record_start, true);
      if (data_len > kMaxDataBytes) return Stop(record_start, false);
      uint8_t op = 0;
      if (!ParseFields(header_.data(), header_len, &fields_) ||
          !FieldAs(fields_, "op", &op))
        return Stop(record_start, false);
      if (op == kOpChunk) {
        std::string compression = fields_["compression"];
        if (compression != "none") {
          ++compressed_chunks_;
          if (!Skip(data_len)) return Stop(record_start, true);
          continue;
        }
        chunk_.resize(data_len);
        chunk_offset_ = offset_;
        const size_t n = Read(chunk_.data(), data_len);
        chunk_.resize(n);
        chunk_pos_ = 0;
        chunk_cut_ = n < data_len;
        if (chunk_cut_) cut_at_ = record_start;
        continue;
      }
      data_.resize(data_len);
      if (Read(data_.data(), data_len) < data_len) return Stop(record_start, true);
      if (op == kOpConnection) AddConnection(fields_, data_.data(), data_len);
      if (op == kOpMessageData && MessageFrom(fields_, data_.data(), data_len, msg))
        return true;
    }
  }

  int64_t offset() const { return offset_; }
  int64_t file_size() const { return file_size_; }
  /// The file ends inside a record (at byte cut_at()).
  bool truncated() const { return truncated_; }
  /// A record header that makes no sense (at byte cut_at()).
  bool corrupt() const { return corrupt_; }
  int64_t cut_at() const { return cut_at_; }
  int64_t compressed_chunks() const { return compressed_chunks_; }

 private:
  struct Connection {
    std::string topic, datatype, md5;
  };

  size_t Read(void* p, size_t n) {
    const size_t got = std::fread(p, 1, n, file_);
    offset_ += static_cast<int64_t>(got);
    return got;
  }
  bool Skip(uint32_t n) {
    if (offset_ + n > file_size_) return false;
    std::fseek(file_, n, SEEK_CUR);
    offset_ += n;
    return true;
  }
  bool Stop(int64_t at, bool truncated) {
    stopped_ = true;
    if (!truncated_ && !corrupt_) {
      cut_at_ = at;
      (truncated ? truncated_ : corrupt_) = true;
    }
    return false;
  }

  // A complete, plausible record at `start` of the chunk: its header parses,
  // a message has a time and a known connection, a connection record parses.
  bool RecordAt(size_t start, size_t* data_at, uint32_t* data_len, uint8_t* op) {
    const size_t n = chunk_.size();
    uint32_t header_len = 0;
    if (n - start < 8) return false;
    std::memcpy(&header_len, &chunk_[start], 4);
    if (header_len > kMaxHeaderBytes || header_len > n - start - 8) return false;
    std::memcpy(data_len, &chunk_[start + 4 + header_len], 4);
    *data_at = start + 8 + header_len;
    if (*data_len > n - *data_at) return false;
    uint32_t conn = 0;
    if (!ParseFields(&chunk_[start + 4], header_len, &fields_) ||
        !FieldAs(fields_, "op", op) || !FieldAs(fields_, "conn", &conn))
      return false;
    if (*op == kOpMessageData) {
      uint64_t time = 0;
      return FieldAs(fields_, "time", &time) && connections_.count(conn);
    }
    if (*op == kOpConnection) {
      Fields conn_fields;
      return ParseFields(&chunk_[*data_at], *data_len, &conn_fields) &&
             conn_fields.count("type");
    }
    return false;
  }

  // The first offset after `from` where a plausible record starts (n if none).
  size_t Resync(size_t from) {
    const size_t n = chunk_.size();
    size_t data_at;
    uint32_t data_len;
    uint8_t op;
    for (size_t h = from; h + 4 <= n; ++h) {
      if (std::memcmp(&chunk_[h], "op=", 3) != 0) continue;
      const size_t lo = h > from + 72 ? h - 72 : from;
      for (size_t s = lo; s + 8 <= h; ++s) {
        const Fields saved = fields_;
        if (RecordAt(s, &data_at, &data_len, &op)) {
          fields_ = saved;
          return s;
        }
      }
    }
    return n;
  }

  bool NextInChunk(RawMessage* msg) {
    const size_t n = chunk_.size();
    while (chunk_pos_ < n) {
      size_t data_at = 0;
      uint32_t data_len = 0;
      uint8_t op = 0;
      if (!RecordAt(chunk_pos_, &data_at, &data_len, &op)) {
        const size_t bad = chunk_pos_;
        const int64_t bad_at = chunk_offset_ + static_cast<int64_t>(bad);
        chunk_pos_ = Resync(bad + 1);
        if (chunk_pos_ >= n && chunk_cut_) break;  // The cut: counted as truncation.
        damage_.push_back(
            "unreadable bytes " + std::to_string(bad_at) + "-" +
            std::to_string(chunk_offset_ + static_cast<int64_t>(chunk_pos_)) +
            " inside a chunk skipped");
        continue;
      }
      chunk_pos_ = data_at + data_len;
      if (op == kOpConnection) AddConnection(fields_, &chunk_[data_at], data_len);
      if (op == kOpMessageData && MessageFrom(fields_, &chunk_[data_at], data_len, msg))
        return true;
    }
    if (chunk_cut_ && !truncated_ && !corrupt_) truncated_ = true;  // cut_at_: the chunk.
    if (chunk_cut_) stopped_ = true;
    chunk_.clear();
    chunk_pos_ = 0;
    chunk_cut_ = false;
    return false;
  }

 public:
  /// Damage found inside chunks since the last call (skipped byte ranges).
  std::vector<std::string> TakeDamage() { return std::move(damage_); }

 private:
  void AddConnection(const Fields& header, const uint8_t* data, uint32_t size) {
    uint32_t id = 0;
    if (!FieldAs(header, "conn", &id)) return;
    Fields conn;
    if (!ParseFields(data, size, &conn)) return;
    Connection& c = connections_[id];
    auto topic = header.find("topic");
    c.topic = topic != header.end() ? topic->second : conn["topic"];
    c.datatype = conn["type"];
    c.md5 = conn["md5sum"];
  }

  bool MessageFrom(const Fields& header, uint8_t* data, uint32_t size, RawMessage* msg) {
    uint32_t id = 0;
    uint64_t time = 0;
    if (!FieldAs(header, "conn", &id) || !FieldAs(header, "time", &time)) return false;
    auto it = connections_.find(id);
    if (it == connections_.end()) return false;  // Its connection record was lost.
    const uint32_t sec = static_cast<uint32_t>(time & 0xffffffffu);
    const uint32_t nsec = static_cast<uint32_t>(time >> 32);
    msg->topic = &it->second.topic;
    msg->datatype = &it->second.datatype;
    msg->md5 = &it->second.md5;
    msg->record_ns = static_cast<int64_t>(sec) * 1'000'000'000 + nsec;
    msg->data = data;
    msg->size = size;
    return true;
  }

  std::FILE* file_ = nullptr;
  int64_t file_size_ = 0, offset_ = 0;
  std::vector<uint8_t> header_, data_, chunk_;
  size_t chunk_pos_ = 0;
  int64_t chunk_offset_ = 0;  ///< File offset of chunk_[0].
  bool chunk_cut_ = false;
  std::vector<std::string> damage_;
  Fields fields_;
  std::map<uint32_t, Connection> connections_;
  bool stopped_ = false, truncated_ = false, corrupt_ = false;
  int64_t cut_at_ = 0;
  int64_t compressed_chunks_ = 0;
};

// Checks the whole structure of a bag before rosbag reads it (rosbag trusts
// lengths and offsets, and corrupted ones make it read out of bounds): every
// record fits the file, chunks hold only complete connection and message
// records, index entries point at message records of their chunk, chunk infos
// at chunks, and the bag header at the index. False with the first problem
// and its byte offset. Compressed chunks are checked only from outside.
class BagValidator {
 public:
  bool Check(const std::string& path, std::string* problem, int64_t* at) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return Fail("cannot open", 0, problem, at);
    const bool ok = Run(f, problem, at);
    std::fclose(f);
    return ok;
  }

 private:
  static bool Fail(const std::string& why, int64_t where, std::string* problem,
                   int64_t* at) {
    *problem = why;
    *at = where;
    return false;
  }

  bool Run(std::FILE* f, std::string* problem, int64_t* at) {
    int64_t offset = kBagMagicLen;
    if (std::fseek(f, kBagMagicLen, SEEK_SET) != 0)
      return Fail("short file", 0, problem, at);
    std::vector<uint8_t> header, data;
    Fields fields;
    uint64_t index_pos = 0;
    uint32_t conn_count = 0, chunk_count = 0, index_conns = 0, index_chunks = 0;
    bool have_bag_header = false, in_index = false, last_chunk_checked = false;
    std::set<uint32_t> connections;
    std::set<uint64_t> chunk_positions;
    std::vector<uint32_t> message_offsets;  // Of the last chunk, sorted.
    fseeko(f, 0, SEEK_END);
    const int64_t size = ftello(f);
    fseeko(f, offset, SEEK_SET);
    while (offset < size) {
      const int64_t start = offset;
      if (have_bag_header && static_cast<uint64_t>(start) == index_pos) in_index = true;
      uint32_t header_len = 0, data_len = 0;
      if (size - offset < 8 || std::fread(&header_len, 4, 1, f) != 1 ||
          header_len > kMaxHeaderBytes || header_len > size - offset - 8)
        return Fail("record header does not fit the file", start, problem, at);
      header.resize(header_len);
      if (std::fread(header.data(), 1, header_len, f) != header_len ||
          std::fread(&data_len, 4, 1, f) != 1 ||
          data_len > size - offset - 8 - header_len)
        return Fail("record data does not fit the file", start, problem, at);
      offset += 8 + int64_t{header_len} + data_len;
      uint8_t op = 0;
      if (!ParseFields(header.data(), header_len, &fields) || !FieldAs(fields, "op", &op))
        return Fail("record header unreadable", start, problem, at);
      const bool read_data = op != kOpChunk || fields["compression"] == "none";
      if (read_data) {
        data.resize(data_len);
        if (std::fread(data.data(), 1, data_len, f) != data_len)
          return Fail("read error", start, problem, at);
      } else if (fseeko(f, data_len, SEEK_CUR) != 0) {
        return Fail("read error", start, problem, at);
      }
      switch (op) {
        case 0x03:
          if (have_bag_header || !FieldAs(fields, "index_pos", &index_pos) ||
              !FieldAs(fields, "conn_count", &conn_count) ||
              !FieldAs(fields, "chunk_count", &chunk_count) || index_pos == 0 ||
              index_pos >= static_cast<uint64_t>(size))
            return Fail("bag header without a valid index position", start, problem, at);
          have_bag_header = true;
          break;
        case kOpChunk: {
          uint32_t chunk_size = 0;
          if (!have_bag_header || in_index || !FieldAs(fields, "size", &chunk_size))
            return Fail("chunk record misplaced or without size", start, problem, at);
          chunk_positions.insert(static_cast<uint64_t>(start));
          message_offsets.clear();
          last_chunk_checked = read_data;
          if (!read_data) break;
          if (chunk_size != data_len)
            return Fail("uncompressed chunk size differs from its data", start, problem,
                        at);
          size_t i = 0;
          while (i < data_len) {
            uint32_t hl = 0, dl = 0;
            if (data_len - i < 4)
              return Fail("chunk ends inside a record", start, problem, at);
            std::memcpy(&hl, &data[i], 4);
            if (hl > data_len - i - 4 || data_len - i - 4 - hl < 4)
              return Fail("chunk record header does not fit", start, problem, at);
            std::memcpy(&dl, &data[i + 4 + hl], 4);
            if (dl > data_len - i - 8 - hl)
              return Fail("chunk record data does not fit", start, problem, at);
            Fields inner;
            uint8_t inner_op = 0;
            uint32_t conn = 0;
            if (!ParseFields(&data[i + 4], hl, &inner) ||
                !FieldAs(inner, "op", &inner_op) || !FieldAs(inner, "conn", &conn))
              return Fail("chunk record header unreadable", start, problem, at);
            if (inner_op == kOpConnection) {
              Fields conn_fields;
              if (!ParseFields(&data[i + 8 + hl], dl, &conn_fields) ||
                  !conn_fields.count("type") || !conn_fields.count("md5sum"))
                return Fail("connection record unreadable", start, problem, at);
              connections.insert(conn);
            } else if (inner_op == kOpMessageData) {
              uint64_t time = 0;
              if (!FieldAs(inner, "time", &time) || !connections.count(conn))
                return Fail("message record without time or connection", start, problem,
                            at);
              message_offsets.push_back(static_cast<uint32_t>(i));
            } else {
              return Fail("unexpected record inside a chunk", start, problem, at);
            }
            i += 8 + hl + dl;
          }
          break;
        }
        case 0x04: {
          uint32_t ver = 0, conn = 0, count = 0;
          if (!FieldAs(fields, "ver", &ver) || ver != 1 ||
              !FieldAs(fields, "conn", &conn) || !FieldAs(fields, "count", &count) ||
              uint64_t{count} * 12 != data_len)
            return Fail("index record unreadable", start, problem, at);
          if (!last_chunk_checked) break;
          for (uint32_t k = 0; k < count; ++k) {
            uint32_t entry_offset;
            std::memcpy(&entry_offset, &data[k * 12 + 8], 4);
            if (!std::binary_search(message_offsets.begin(), message_offsets.end(),
                                    entry_offset))
              return Fail("index entry points at no message", start, problem, at);
          }
          break;
        }
        case 0x06: {
          uint32_t ver = 0, count = 0;
          uint64_t chunk_pos = 0;
          if (!in_index || !FieldAs(fields, "ver", &ver) || ver != 1 ||
              !FieldAs(fields, "chunk_pos", &chunk_pos) ||
              !FieldAs(fields, "count", &count) || uint64_t{count} * 8 != data_len ||
              !chunk_positions.count(chunk_pos))
            return Fail("chunk info record unreadable", start, problem, at);
          ++index_chunks;
          break;
        }
        case kOpConnection: {
          uint32_t conn = 0;
          Fields conn_fields;
          if (!FieldAs(fields, "conn", &conn) || !fields.count("topic") ||
              !ParseFields(data.data(), data_len, &conn_fields) ||
              !conn_fields.count("type"))
            return Fail("connection record unreadable", start, problem, at);
          if (in_index) ++index_conns;
          break;
        }
        default:
          return Fail("unknown record op " + std::to_string(op), start, problem, at);
      }
    }
    if (!in_index)
      return Fail("index position is not a record", int64_t(index_pos), problem, at);
    if (index_conns != conn_count || index_chunks != chunk_count)
      return Fail("index counts differ from the bag header", int64_t(index_pos), problem,
                  at);
    return true;
  }
};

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
    if (!BagValidator().Check(path(), &open_error_, &bad_at)) {
      open_error_ += " at byte " + std::to_string(bad_at);
      return OpenScanner(error);
    }
    try {
      bag_.open(path(), rosbag::bagmode::Read);
      view_ = std::make_unique<rosbag::View>(bag_);
      view_size_ = view_->size();
      it_ = view_->begin();
      return true;
    } catch (const std::exception& e) {
      // No usable index: a truncated or unfinished recording. Scan it.
      open_error_ = e.what();
      view_.reset();
      try {
        bag_.close();
      } catch (const std::exception&) {
      }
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
    else
      rejections_.Add("bag_unindexed", name_, 0, "",
                      "index not usable (" + open_error_ + "); all records were scanned");
    if (scanner_->compressed_chunks() > 0)
      rejections_.Add("bag_compressed_unindexed", name_, 0, "",
                      std::to_string(scanner_->compressed_chunks()) +
                          " compressed chunks cannot be read without the index");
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
  rosbag::Bag bag_;
  std::unique_ptr<rosbag::View> view_;
  rosbag::View::iterator it_;
  uint32_t view_size_ = 0;
  int64_t read_ = 0;
  std::string open_error_;
  std::unique_ptr<BagScanner> scanner_;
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
