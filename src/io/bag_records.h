// Internal to io: the record structure of a ROS bag (format 2.0) read
// without rosbag: the record scanner that reads a bag without its index up to
// the damage, and the structural validator that checks a bag before rosbag
// (which trusts lengths and offsets) reads it.
#pragma once

#include <bzlib.h>
#include <roslz4/lz4s.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace feeler::io::internal {

constexpr char kBagMagic[] = "#ROSBAG V2.0\n";
constexpr size_t kBagMagicLen = 13;
constexpr uint32_t kMaxHeaderBytes = 1u << 20;
constexpr uint32_t kMaxDataBytes = 256u << 20;
constexpr uint8_t kOpMessageData = 0x02;
constexpr uint8_t kOpChunk = 0x05;
constexpr uint8_t kOpConnection = 0x07;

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

// Decompresses a chunk's data (`compression` "none", "lz4" or "bz2") into
// `out`, which must come out exactly `size` bytes (the chunk header's size).
// False for an unknown compression or damaged data.
inline bool DecompressChunk(const std::string& compression, const uint8_t* in, uint32_t n,
                            uint32_t size, std::vector<uint8_t>* out) {
  if (size > kMaxDataBytes) return false;
  if (compression == "none") {
    if (n != size) return false;
    out->assign(in, in + n);
    return true;
  }
  // One spare byte: data that decompresses to more than `size` is damaged.
  out->resize(size_t{size} + 1);
  char* src = reinterpret_cast<char*>(const_cast<uint8_t*>(in));
  char* dst = reinterpret_cast<char*>(out->data());
  unsigned int got = size + 1;
  bool ok = false;
  if (compression == "lz4")
    ok = roslz4_buffToBuffDecompress(src, n, dst, &got) == ROSLZ4_OK;
  else if (compression == "bz2")
    ok = BZ2_bzBuffToBuffDecompress(dst, &got, src, n, 0, 0) == BZ_OK;
  if (!ok || got != size) return false;
  out->resize(size);
  return true;
}

// Scans a bag file record by record, without its index (format 2.0: records
// are `u32 header_len, header, u32 data_len, data`; chunks hold connection and
// message records). Compressed chunks are decompressed; one that does not
// decompress is skipped and reported. After a record header that makes no
// sense, the scan resynchronises on the next plausible record.
class BagScanner {
 public:
  ~BagScanner() {
    if (file_) std::fclose(file_);
  }
  bool Open(const std::string& path, std::string* error) {
    file_ = std::fopen(path.c_str(), "rb");
    std::error_code ec;
    file_size_ = static_cast<int64_t>(std::filesystem::file_size(path, ec));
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
      if (got < 4) return Stop(record_start, true);
      if (header_len > kMaxHeaderBytes) {
        if (ResyncFile(record_start)) continue;
        return Stop(record_start, false);
      }
      header_.resize(header_len);
      if (Read(header_.data(), header_len) < header_len) return Stop(record_start, true);
      if (Read(&data_len, 4) < 4) return Stop(record_start, true);
      uint8_t op = 0;
      if (data_len > kMaxDataBytes ||
          !ParseFields(header_.data(), header_len, &fields_) ||
          !FieldAs(fields_, "op", &op)) {
        if (ResyncFile(record_start)) continue;
        return Stop(record_start, false);
      }
      if (op == kOpChunk) {
        std::string compression = fields_["compression"];
        if (compression != "none") {
          uint32_t size = 0;
          const int64_t data_at = offset_;
          data_.resize(data_len);
          if (Read(data_.data(), data_len) < data_len) return Stop(record_start, true);
          if (!FieldAs(fields_, "size", &size) ||
              !DecompressChunk(compression, data_.data(), data_len, size, &chunk_)) {
            ++compressed_chunks_;
            damage_.push_back("compressed chunk (" + compression + ") at byte " +
                              std::to_string(record_start) +
                              " does not decompress; its messages were skipped");
            chunk_.clear();
            continue;
          }
          // Offsets inside a decompressed chunk are not file offsets: damage
          // found in it is located at the chunk's data.
          chunk_offset_ = data_at;
          chunk_pos_ = 0;
          chunk_cut_ = false;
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
  /// Compressed chunks that did not decompress (their messages are lost).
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
  // A top-level record at `start` of `buf` whose header parses with a known
  // op and whose lengths fit the file (`buf` begins at file offset `base`).
  bool TopRecordAt(const std::vector<uint8_t>& buf, size_t start, int64_t base) {
    const size_t n = buf.size();
    uint32_t header_len = 0, data_len = 0;
    if (n - start < 8) return false;
    std::memcpy(&header_len, &buf[start], 4);
    if (header_len > n - start - 8) return false;
    std::memcpy(&data_len, &buf[start + 4 + header_len], 4);
    const int64_t end = base + static_cast<int64_t>(start) + 8 + header_len + data_len;
    Fields fields;
    uint8_t op = 0;
    if (data_len > kMaxDataBytes || end > file_size_ ||
        !ParseFields(&buf[start + 4], header_len, &fields) || !FieldAs(fields, "op", &op))
      return false;
    return op >= kOpMessageData && op <= kOpConnection;
  }

  // After an unreadable record at `bad`, moves to the next plausible record
  // (a header holding "op=" within 72 bytes of its start) and reports the
  // skipped bytes. False if none is found (the file offset is then undefined).
  bool ResyncFile(int64_t bad) {
    constexpr size_t kWindow = 1 << 20, kLook = 4096;
    for (int64_t base = bad + 1; base < file_size_; base += kWindow) {
      std::vector<uint8_t> buf(
          static_cast<size_t>(std::min<int64_t>(kWindow + kLook, file_size_ - base)));
      if (std::fseek(file_, base, SEEK_SET) != 0 ||
          std::fread(buf.data(), 1, buf.size(), file_) != buf.size())
        return false;
      const size_t last = std::min(kWindow, buf.size());
      for (size_t h = 0; h + 3 <= buf.size(); ++h) {
        if (std::memcmp(&buf[h], "op=", 3) != 0) continue;
        for (size_t s = h > 72 ? h - 72 : 0; s + 8 <= h && s < last; ++s) {
          if (!TopRecordAt(buf, s, base)) continue;
          const int64_t to = base + static_cast<int64_t>(s);
          damage_.push_back("unreadable bytes " + std::to_string(bad) + "-" +
                            std::to_string(to) + " skipped (a damaged record)");
          offset_ = to;
          return std::fseek(file_, to, SEEK_SET) == 0;
        }
      }
    }
    return false;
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
// and its byte offset. It stops at the first compressed chunk (compressed()):
// such a bag is read by BagScanner, which decompresses each chunk once and
// does not use the index (rosbag would decompress every chunk again).
class BagValidator {
 public:
  /// The check stopped at a compressed chunk.
  bool compressed() const { return compressed_; }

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
      data.resize(data_len);
      if (std::fread(data.data(), 1, data_len, f) != data_len)
        return Fail("read error", start, problem, at);
      if (op == kOpChunk) {
        // A compressed chunk is checked as its decompressed records: rosbag
        // trusts the index offsets into it as much as into a plain one.
        uint32_t chunk_size = 0;
        const std::string compression = fields["compression"];
        if (!FieldAs(fields, "size", &chunk_size) ||
            (compression != "none" && compression != "lz4" && compression != "bz2"))
          return Fail("chunk record without size or with an unknown compression", start,
                      problem, at);
        if (compression != "none") {
          compressed_ = true;
          return Fail("compressed chunk (read without the index)", start, problem, at);
        }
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
          last_chunk_checked = true;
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
          if (!last_chunk_checked)
            return Fail("index record before any chunk", start, problem, at);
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

  bool compressed_ = false;
};

}  // namespace feeler::io::internal
