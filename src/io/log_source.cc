#include "feeler/io/log_source.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string_view>
#include <thread>
#include <vector>

#include "io/bag_module.h"

namespace feeler::io {
namespace fs = std::filesystem;

namespace internal {
// Tests only: called by the read-ahead thread before each event it reads
// (it may throw, as a failing read would). Set before the log is opened.
std::function<void()>& ReadAheadFaultForTesting() {
  static std::function<void()> fault;
  return fault;
}
}  // namespace internal

namespace {

bool IsValidGraphName(const std::string& name) {
  if (name.size() < 2 || name[0] != '/' || name.back() == '/') return false;
  for (size_t i = 1; i < name.size(); ++i) {
    const char c = name[i];
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '/';
    if (!ok) return false;
    if (c == '/' && name[i - 1] == '/') return false;
  }
  return true;
}

// The first and last stamps of the data rows of the CSV file at `path`, from
// its head and its tail only (each the median of up to five parseable stamps,
// so that one bad row does not move it). False for a file that cannot be read
// or has no parseable row.
//
// The head and the tail are read 4 KB first (a log's rows are ~100 bytes):
// the stamps found there are those of the 64 KB chunks whenever 4 KB holds
// five parseable rows that the chunk does not cut; else 64 KB as before.
bool StampSpan(const std::string& path, int64_t* first_ns, int64_t* last_ns,
               long chunk = 1 << 12) {
  constexpr long kChunk = 1 << 16;
  constexpr size_t kStamps = 5;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  std::string head(chunk, '\0'), tail;
  head.resize(std::fread(head.data(), 1, head.size(), f));
  long size = -1;
  if (std::fseek(f, 0, SEEK_END) == 0) size = std::ftell(f);
  const bool whole = size >= 0 && size <= chunk;
  if (!whole && size > chunk && std::fseek(f, size - chunk, SEEK_SET) == 0) {
    tail.assign(chunk, '\0');
    tail.resize(std::fread(tail.data(), 1, tail.size(), f));
  }
  std::fclose(f);
  if (whole) tail = head;
  if (chunk < kChunk && !whole) {
    // The head's rows up to its last newline (a cut row's stamp may parse
    // short) and the tail's after its first (the cut one) must hold five
    // parseable stamps each; then the 64 KB chunks (or the whole file) give
    // the same first and last five.
    const size_t cut = head.rfind('\n');
    if (cut == std::string::npos || tail.empty())
      return StampSpan(path, first_ns, last_ns, kChunk);
    head.resize(cut + 1);
  }
  // The stamps of the lines of `text` after its first line (the header, or a
  // line cut by the chunk's start).
  auto stamps = [](std::string_view text) {
    std::vector<int64_t> out;
    size_t start = text.find('\n');
    while (start != std::string_view::npos && start + 1 < text.size()) {
      const size_t end = text.find('\n', start + 1);
      const std::string_view line =
          text.substr(start + 1, end == std::string_view::npos ? std::string_view::npos
                                                               : end - start - 1);
      int64_t s;
      if (ParseInt64(line.substr(0, line.find_first_of(",\r")), &s)) out.push_back(s);
      start = end;
    }
    return out;
  };
  auto median = [](std::vector<int64_t> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  std::vector<int64_t> a = stamps(head), b = stamps(tail);
  if (chunk < kChunk && !whole && (a.size() < kStamps || b.size() < kStamps))
    return StampSpan(path, first_ns, last_ns, kChunk);
  if (a.empty() || b.empty()) return false;
  a.resize(std::min(a.size(), kStamps));
  b.erase(b.begin(), b.end() - std::min(b.size(), kStamps));
  *first_ns = median(a);
  *last_ns = median(b);
  return true;
}

// A log directory: one row held per CSV stream; the smallest stamp goes next.
//
// Forward clock jumps. A forward jump in one stream has the stamps of a gap
// (CsvReader keeps it). What tells them apart is the stream's end: a gap loses
// rows and the stream still ends with the others; after a jump it ends late
// by the jump. A stream that does not start later than the others but ends
// more than kMinForwardJumpS after all of them expects a forward jump of that
// size: its first step that exceeds the nominal step (the median of its last
// five) by that much, within max(50 ms, 20 %), is taken as the jump, and this
// row and all later ones are shifted back so that it follows the previous row
// by the nominal step; counted once as `clock_jump_realigned`. A constant
// clock offset has no such step and is left as it is (LocaliseLog reports it).
class DirectorySource final : public LogSource {
 public:
  explicit DirectorySource(const std::string& path) : LogSource(path, false) {}

  bool Open(const LogInfo& info, std::string* error) {
    info_ = info;
    if (!haptic_.Open(info, error)) return false;
    std::error_code ec;
    auto open_optional = [&](auto& stream, bool* present) {
      using S = std::decay_t<decltype(stream)>;
      *present = fs::exists(info.path(S::FileName()), ec);
      return !*present || stream.Open(info, error);
    };
    if (!open_optional(motor_cmd_, &present_[1]) ||
        !open_optional(mocap_, &present_[2]) || !open_optional(imu_, &present_[3]) ||
        !open_optional(depth_, &present_[4]))
      return false;
    present_[0] = true;
    for (int i = 0; i < kNumLogStreams; ++i) need_refill_[i] = present_[i];
    ExpectForwardJumps(info);
    return true;
  }

  ~DirectorySource() override { StopReadAhead(); }

  // Parses the files in a second thread, a batch of events ahead of Next():
  // the events, their order and the rejections are those of reading in this
  // thread (the rejections of a batch are counted when Next() reaches it).
  void StartReadAhead() {
    ahead_ = true;
    sink_ = &filling_.rejections;
    for (Batch* b : {&filling_, &ready_, &current_}) {
      b->events.reserve(kBatchEvents);
      b->text_at.reserve(kBatchEvents);
    }
    thread_ = std::thread([this] { ReadAhead(); });
  }

  bool Next(LogEvent* event) override {
    const bool got = ahead_ ? NextAhead(event) : ReadNext(event);
    if (got) ++counts_[static_cast<int>(event->stream)];
    return got;
  }

  double progress() const override { return ahead_ ? current_.progress : ReadProgress(); }

 private:
  // The next event of the merged files.
  bool ReadNext(LogEvent* event) {
    // Refill the streams whose row was returned last time (only now, so that
    // the haptic text returned before stayed valid until this call).
    for (int i = 0; i < kNumLogStreams; ++i)
      if (need_refill_[i]) Refill(i);
    int best = -1;
    for (int i = 0; i < kNumLogStreams; ++i)
      if (has_head_[i] && (best < 0 || head_.stamp(i) < head_.stamp(best))) best = i;
    if (best < 0) return false;
    event->stream = static_cast<LogStreamId>(best);
    event->stamp_ns = head_.stamp(best);
    switch (event->stream) {
      case LogStreamId::kHaptic:
        event->haptic = head_.haptic;
        break;
      case LogStreamId::kMotorCmd:
        event->motor_cmd = head_.motor_cmd;
        break;
      case LogStreamId::kMocap:
        event->mocap = head_.mocap;
        break;
      case LogStreamId::kImu:
        event->imu = head_.imu;
        break;
      case LogStreamId::kDepth:
        event->depth = head_.depth;
        break;
    }
    has_head_[best] = false;
    need_refill_[best] = true;
    return true;
  }

  double ReadProgress() const {
    int64_t read = 0, size = 0;
    auto add = [&](const CsvReader& r, bool present) {
      if (!present) return;
      read += r.bytes_read();
      size += r.file_size();
    };
    add(haptic_.reader(), present_[0]);
    add(motor_cmd_.reader(), present_[1]);
    add(mocap_.reader(), present_[2]);
    add(imu_.reader(), present_[3]);
    add(depth_.reader(), present_[4]);
    return size > 0 ? std::min(1.0, static_cast<double>(read) / size) : 1.0;
  }

  // Read-ahead: events go over in batches (~0.2 MB each, three in all), one
  // lock and one wake-up per batch: on a loaded machine a wake-up can wait
  // for a time slice. A haptic event's text is copied into the batch
  // (text_at: its offset there). Each batch's pages are written for the first
  // time once, and a first write costs a page fault (≈ 13 µs of system time
  // here): 4096 events a batch were 2.5 MB, 620 faults, for a 70 s log.
  static constexpr size_t kBatchEvents = 1024;
  struct Batch {
    std::vector<LogEvent> events;
    std::vector<size_t> text_at;
    std::string text;
    RejectionLog rejections;
    double progress = 0.0;
    bool last = false;           ///< No event after this batch.
    std::exception_ptr failure;  ///< What ended the reading (last batch only).
    void Clear() {
      events.clear();
      text_at.clear();
      text.clear();
      rejections = RejectionLog();
      last = false;
      failure = nullptr;
    }
  };

  // An exception of the reading (it would have left ReadNext() in the
  // caller's thread) ends the batch being filled: it is handed over as the
  // last one, with the exception, which NextAhead() rethrows in the caller's
  // thread after the events read before it.
  void ReadAhead() {
    const std::function<void()> fault = internal::ReadAheadFaultForTesting();
    LogEvent e;
    for (;;) {
      bool got = false;
      try {
        if (fault) fault();
        got = ReadNext(&e);
      } catch (...) {
        filling_.failure = std::current_exception();
      }
      if (got) {
        filling_.text_at.push_back(filling_.text.size());
        if (e.stream == LogStreamId::kHaptic) filling_.text.append(e.haptic.data);
        filling_.events.push_back(e);
      }
      if (got && filling_.events.size() < kBatchEvents) continue;
      filling_.progress = ReadProgress();
      filling_.last = !got;
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [this] { return !ready_full_ || stop_; });
      if (stop_) return;
      std::swap(filling_, ready_);
      ready_full_ = true;
      changed_.notify_all();
      lock.unlock();
      filling_.Clear();
      if (!got) return;
    }
  }

  bool NextAhead(LogEvent* event) {
    while (next_ == current_.events.size()) {
      if (current_.failure) std::rethrow_exception(current_.failure);
      if (current_.last) return false;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        changed_.wait(lock, [this] { return ready_full_; });
        std::swap(ready_, current_);
        ready_full_ = false;
      }
      changed_.notify_all();
      next_ = 0;
      rejections_.Merge(current_.rejections);
    }
    // As ReadNext(): the stream's row only, the others left as they were.
    const LogEvent& e = current_.events[next_];
    event->stream = e.stream;
    event->stamp_ns = e.stamp_ns;
    switch (e.stream) {
      case LogStreamId::kHaptic:
        event->haptic = e.haptic;
        event->haptic.data = std::string_view(current_.text)
                                 .substr(current_.text_at[next_], e.haptic.data.size());
        break;
      case LogStreamId::kMotorCmd:
        event->motor_cmd = e.motor_cmd;
        break;
      case LogStreamId::kMocap:
        event->mocap = e.mocap;
        break;
      case LogStreamId::kImu:
        event->imu = e.imu;
        break;
      case LogStreamId::kDepth:
        event->depth = e.depth;
        break;
    }
    ++next_;
    return true;
  }

  void StopReadAhead() {
    if (!thread_.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    changed_.notify_all();
    thread_.join();
  }

  struct Heads {
    HapticRow haptic;
    MotorCmdRow motor_cmd;
    MocapRow mocap;
    ImuRow imu;
    DepthRow depth;
    int64_t stamp(int i) const {
      switch (i) {
        case 0:
          return haptic.stamp_ns;
        case 1:
          return motor_cmd.stamp_ns;
        case 2:
          return mocap.stamp_ns;
        case 3:
          return imu.stamp_ns;
        default:
          return depth.stamp_ns;
      }
    }
  };

  static constexpr double kMinForwardJumpS = 0.1;

  void ExpectForwardJumps(const LogInfo& info) {
    const char* names[kNumLogStreams] = {
        HapticStream::FileName(), MotorCmdStream::FileName(), MocapStream::FileName(),
        ImuStream::FileName(), DepthStream::FileName()};
    int64_t first[kNumLogStreams] = {}, last[kNumLogStreams] = {};
    bool span[kNumLogStreams] = {};
    for (int k = 0; k < kNumLogStreams; ++k)
      span[k] = present_[k] && StampSpan(info.path(names[k]), &first[k], &last[k]);
    for (int k = 0; k < kNumLogStreams; ++k) {
      if (!span[k]) continue;
      double others_first = -HUGE_VAL, others_last = -HUGE_VAL;
      for (int j = 0; j < kNumLogStreams; ++j) {
        if (j == k || !span[j]) continue;
        others_first = std::max(others_first, double(first[j]));
        others_last = std::max(others_last, double(last[j]));
      }
      // In double: stamps are user input, their differences may not fit int64.
      const double late_end_s = (double(last[k]) - others_last) * 1e-9;
      const double late_start_s = (double(first[k]) - others_first) * 1e-9;
      if (late_end_s > kMinForwardJumpS && late_end_s < 1e5 &&
          late_start_s < kMinForwardJumpS) {
        jump_[k].expect_ns = std::llround(late_end_s * 1e9);
        jump_[k].tolerance_ns = std::llround(std::max(0.05, 0.2 * late_end_s) * 1e9);
      }
    }
  }

  // Re-aligns stream i's new head by the forward jump found so far, or finds it.
  void Realign(int i, int64_t* stamp_ns, const CsvReader& reader) {
    ForwardJump& j = jump_[i];
    if (j.expect_ns == 0 && j.offset_ns == 0) return;
    int64_t stamp = *stamp_ns;
    if (__builtin_add_overflow(*stamp_ns, j.offset_ns, &stamp)) return;
    if (j.expect_ns > 0 && j.have_last) {
      int64_t s[5];
      std::copy(j.steps_ns, j.steps_ns + j.num_steps, s);
      std::nth_element(s, s + j.num_steps / 2, s + j.num_steps);
      const int64_t step = j.num_steps > 0 ? s[j.num_steps / 2] : 0;
      const double excess = double(stamp) - double(j.last_ns) - double(step);
      if (j.num_steps > 0 && std::abs(excess - double(j.expect_ns)) <= j.tolerance_ns) {
        const int64_t shift = std::llround(excess);
        j.offset_ns -= shift;
        stamp -= shift;
        j.expect_ns = 0;
        sink_->Add("clock_jump_realigned", reader.file_name(), reader.line(), "stamp_ns",
                   std::to_string(*stamp_ns) + " is " + std::to_string(excess * 1e-9) +
                       " s later than a step after the previous stamp, and the "
                       "stream ends that much after the others: a forward clock "
                       "jump; later stamps shifted by -" +
                       std::to_string(shift * 1e-9) + " s");
      }
    }
    if (j.have_last && stamp > j.last_ns) {
      j.steps_ns[j.step_head] = stamp - j.last_ns;
      j.step_head = (j.step_head + 1) % 5;
      j.num_steps = std::min(j.num_steps + 1, 5);
    }
    j.have_last = true;
    j.last_ns = stamp;
    *stamp_ns = stamp;
  }

  void Refill(int i) {
    need_refill_[i] = false;
    switch (i) {
      case 0:
        has_head_[i] = haptic_.Next(&head_.haptic, sink_);
        break;
      case 1:
        has_head_[i] = motor_cmd_.Next(&head_.motor_cmd, sink_);
        break;
      case 2:
        has_head_[i] = mocap_.Next(&head_.mocap, sink_);
        break;
      case 3:
        has_head_[i] = imu_.Next(&head_.imu, sink_);
        break;
      case 4:
        has_head_[i] = depth_.Next(&head_.depth, sink_);
        break;
    }
    if (!has_head_[i]) return;
    switch (i) {
      case 0:
        return Realign(i, &head_.haptic.stamp_ns, haptic_.reader());
      case 1:
        return Realign(i, &head_.motor_cmd.stamp_ns, motor_cmd_.reader());
      case 2:
        return Realign(i, &head_.mocap.stamp_ns, mocap_.reader());
      case 3:
        return Realign(i, &head_.imu.stamp_ns, imu_.reader());
      default:
        return Realign(i, &head_.depth.stamp_ns, depth_.reader());
    }
  }

  struct ForwardJump {
    int64_t expect_ns = 0, tolerance_ns = 0;  ///< expect 0: none (or found).
    int64_t offset_ns = 0;                    ///< Added to the stream's stamps.
    bool have_last = false;
    int64_t last_ns = 0;
    int64_t steps_ns[5] = {};
    int num_steps = 0, step_head = 0;
  };
  ForwardJump jump_[kNumLogStreams];

  HapticStream haptic_;
  MotorCmdStream motor_cmd_;
  MocapStream mocap_;
  ImuStream imu_;
  DepthStream depth_;
  Heads head_;
  bool present_[kNumLogStreams] = {};
  bool has_head_[kNumLogStreams] = {};
  bool need_refill_[kNumLogStreams] = {};

  // Where the reading counts its rejections: rejections_, or with read-ahead
  // the batch being filled.
  RejectionLog* sink_ = &rejections_;
  bool ahead_ = false;
  Batch filling_, ready_, current_;  // The reader's, handed over, Next()'s.
  size_t next_ = 0;                  // current_'s next event.
  std::mutex mutex_;
  std::condition_variable changed_;
  bool ready_full_ = false, stop_ = false;
  std::thread thread_;
};

}  // namespace

bool BagTopics::IsValid(std::string* error) const {
  const std::pair<const char*, const std::string*> topics[] = {{"haptic", &haptic},
                                                               {"motor_cmd", &motor_cmd},
                                                               {"mocap", &mocap},
                                                               {"imu", &imu},
                                                               {"depth", &depth}};
  for (size_t i = 0; i < std::size(topics); ++i) {
    if (!IsValidGraphName(*topics[i].second)) {
      *error = std::string("topic for ") + topics[i].first + ": '" + *topics[i].second +
               "' is not a ROS topic name (expected e.g. /data_opencm)";
      return false;
    }
    for (size_t j = 0; j < i; ++j)
      if (*topics[i].second == *topics[j].second) {
        *error = std::string("topic ") + *topics[i].second + " is used for both " +
                 topics[j].first + " and " + topics[i].first;
        return false;
      }
  }
  return true;
}

const char* LogStreamName(LogStreamId id) {
  switch (id) {
    case LogStreamId::kHaptic:
      return "haptic";
    case LogStreamId::kMotorCmd:
      return "motor_cmd";
    case LogStreamId::kMocap:
      return "mocap";
    case LogStreamId::kImu:
      return "imu";
    case LogStreamId::kDepth:
      return "depth";
  }
  return "?";
}

bool IsBagPath(const std::string& path) {
  return path.size() > 4 && path.compare(path.size() - 4, 4, ".bag") == 0;
}

bool ResolveLogInfo(const std::string& path, LogInfo* info, bool* has_log_yaml,
                    std::string* error) {
  std::error_code ec;
  *info = LogInfo();
  fs::path folder = path;
  if (IsBagPath(path)) {
    if (!fs::exists(path, ec)) {
      *error = path + ": no such bag file";
      return false;
    }
    if (fs::is_directory(path, ec)) {
      *error = path + ": is a directory, expected a bag file";
      return false;
    }
    folder = fs::path(path).parent_path();
    if (folder.empty()) folder = ".";
  } else if (!fs::exists(path, ec)) {
    *error = path + ": no such log directory or bag";
    return false;
  } else if (!fs::is_directory(path, ec)) {
    *error = path + ": not a log directory (and no .bag extension)";
    return false;
  }
  *has_log_yaml = fs::exists(folder / "log.yaml", ec);
  if (*has_log_yaml) return ReadLogInfo(folder.string(), info, error);
  info->directory = folder.string();
  info->has_truth = fs::is_directory(folder / "truth", ec);
  return true;
}

std::unique_ptr<LogSource> OpenLog(const std::string& path, const BagTopics& topics,
                                   std::string* error) {
  LogInfo info;
  bool has_log_yaml = false;
  if (IsBagPath(path) && !topics.IsValid(error)) return nullptr;
  if (!ResolveLogInfo(path, &info, &has_log_yaml, error)) return nullptr;
  if (IsBagPath(path)) {
    std::string load_error;
    const internal::BagFunctions* bag = internal::LoadBagFunctions(&load_error);
    if (bag == nullptr) {
      *error = path + ": " + load_error;
      return nullptr;
    }
    return bag->open(path, info, topics, error);
  }
  auto source = std::make_unique<DirectorySource>(path);
  if (!source->Open(info, error)) return nullptr;
  if (std::thread::hardware_concurrency() > 1) source->StartReadAhead();
  return source;
}

}  // namespace feeler::io
