#include "feeler/io/csv_reader.h"

#include <algorithm>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstring>
#include <filesystem>

namespace feeler::io {
namespace {

constexpr size_t kBufferBytes = 1 << 16;
constexpr size_t kMaxLineBytes = 1 << 20;  ///< Longer lines are rejected, not held.

std::string Printable(std::string_view s, size_t max_len = 40) {
  std::string out;
  for (unsigned char c : s.substr(0, max_len))
    out += (c >= 32 && c < 127) ? char(c) : '?';
  if (s.size() > max_len) out += "...";
  return out;
}

}  // namespace

bool ParseInt64(std::string_view s, int64_t* v) {
  if (s.empty()) return false;
  const char* b = s.data();
  if (*b == '+') ++b;
  auto [p, ec] = std::from_chars(b, s.data() + s.size(), *v);
  return ec == std::errc() && p == s.data() + s.size();
}

bool ParseDouble(std::string_view s, double* v, bool allow_nan) {
  if (s.empty()) return false;
  const char* b = s.data();
  if (*b == '+') ++b;
  auto [p, ec] = std::from_chars(b, s.data() + s.size(), *v);
  if (ec != std::errc() || p != s.data() + s.size()) return false;
  if (std::isnan(*v)) return allow_nan;
  return std::isfinite(*v);
}

CsvReader::~CsvReader() {
  if (file_) std::fclose(file_);
}

bool CsvReader::Open(const std::string& path, const std::vector<std::string>& columns,
                     std::string* error) {
  file_name_ = std::filesystem::path(path).filename().string();
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    *error = path + ": is a directory, expected a CSV file";
    return false;
  }
  file_ = std::fopen(path.c_str(), "rb");
  if (!file_) {
    *error = path + ": cannot open (" + std::strerror(errno) + ")";
    return false;
  }
  file_size_ = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  buf_cap_ = kBufferBytes;
  buf_.reset(new char[buf_cap_]);
  num_columns_ = columns.size();
  std::string expected;
  for (size_t i = 0; i < columns.size(); ++i) expected += (i ? "," : "") + columns[i];
  std::string_view header;
  if (!ReadLine(&header)) {
    *error = path + ": empty file, expected the header '" + expected + "'";
    return false;
  }
  if (header.size() >= 3 && std::memcmp(header.data(), "\xEF\xBB\xBF", 3) == 0)
    header.remove_prefix(3);  // UTF-8 byte-order mark.
  if (!header.empty() && header.back() == '\r') header.remove_suffix(1);
  if (header != expected) {
    *error = path + ":1: header is '" + Printable(header, 120) + "', expected '" +
             expected + "'";
    return false;
  }
  return true;
}

bool CsvReader::ReadLine(std::string_view* line) {
  while (true) {
    // Look for a newline in the buffered bytes.
    const char* b = buf_.get() + buf_begin_;
    const size_t n = buf_end_ - buf_begin_;
    const void* nl = n ? std::memchr(b, '\n', n) : nullptr;
    if (nl) {
      const size_t len = static_cast<const char*>(nl) - b;
      buf_begin_ += len + 1;
      ++line_;
      if (!long_line_.empty()) {
        long_line_.append(b, len);
        *line = long_line_;
        return true;
      }
      *line = std::string_view(b, len);
      return true;
    }
    if (eof_) {
      if (n == 0 && long_line_.empty()) return false;
      // Last line without a newline.
      buf_begin_ = buf_end_;
      ++line_;
      if (!long_line_.empty()) {
        long_line_.append(b, n);
        *line = long_line_;
      } else {
        *line = std::string_view(b, n);
      }
      return true;
    }
    // Compact and refill.
    if (buf_begin_ > 0) {
      std::memmove(buf_.get(), b, n);
      buf_begin_ = 0;
      buf_end_ = n;
    }
    if (buf_end_ == buf_cap_) {  // A line longer than the buffer: spill it.
      if (long_line_.size() < kMaxLineBytes) long_line_.append(buf_.get(), buf_end_);
      buf_end_ = 0;
    }
    const size_t got = std::fread(buf_.get() + buf_end_, 1, buf_cap_ - buf_end_, file_);
    bytes_read_ += static_cast<int64_t>(got);
    buf_end_ += got;
    if (got == 0) eof_ = true;
  }
}

void CsvReader::Accept(int64_t stamp_ns) {
  // A step that does not fit int64 (stamps are user input: INT64_MIN, then a
  // real one) is no nominal step: not recorded.
  int64_t step = 0;
  if (have_last_ && stamp_ns > last_stamp_ns_ &&
      !__builtin_sub_overflow(stamp_ns, last_stamp_ns_, &step)) {
    steps_ns_[step_head_] = step;
    step_head_ = (step_head_ + 1) % 5;
    num_steps_ = std::min(num_steps_ + 1, 5);
  }
  have_last_ = true;
  last_stamp_ns_ = stamp_ns;
}

int64_t CsvReader::NominalStep() const {
  if (num_steps_ == 0) return 1;
  int64_t s[5];
  std::copy(steps_ns_, steps_ns_ + num_steps_, s);
  std::nth_element(s, s + num_steps_ / 2, s + num_steps_);
  return s[num_steps_ / 2];
}

bool CsvReader::ReadAhead() {
  std::string_view line;
  while (true) {
    long_line_.clear();
    if (!ReadLine(&line)) return false;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.empty()) continue;  // Blank lines carry nothing: not an error.
    Pending& p = pending_[(pending_head_ + pending_size_) % kRing];
    ++pending_size_;
    p.line = line_;
    p.reason = nullptr;
    p.field = "";
    if (line.size() >= kMaxLineBytes) {
      p.reason = "line_too_long";
      p.detail = "line longer than 1 MiB";
      return true;
    }
    size_t columns = 1;
    for (char c : line) columns += c == ',';
    if (columns != num_columns_) {
      p.reason = "column_count";
      p.detail =
          std::to_string(columns) + " columns, expected " + std::to_string(num_columns_);
      return true;
    }
    const std::string_view first = line.substr(0, line.find(','));
    if (!ParseInt64(first, &p.stamp)) {
      p.reason = "bad_stamp";
      p.field = "stamp_ns";
      p.detail = "'" + Printable(first) + "' is not an integer";
      return true;
    }
    p.text.assign(line.data(), line.size());
    ++pending_valid_;
    return true;
  }
}

bool CsvReader::Next(int64_t* stamp_ns, std::vector<std::string_view>* fields,
                     RejectionLog* rejections) {
  while (true) {
    while (pending_size_ < kRing && pending_valid_ <= kLookahead && ReadAhead()) {
    }
    if (pending_size_ == 0) return false;
    Pending& c = pending_[pending_head_];
    pending_head_ = (pending_head_ + 1) % kRing;
    --pending_size_;
    row_line_ = c.line;
    if (c.reason) {
      rejections->Add(c.reason, file_name_, c.line, c.field, c.detail);
      continue;
    }
    --pending_valid_;
    std::swap(current_, c.text);
    const int64_t raw = c.stamp;
    // Stamps with the current re-alignment (saturating: a stamp is user input).
    auto shifted = [this](int64_t file_stamp) {
      int64_t out;
      if (__builtin_add_overflow(file_stamp, offset_ns_, &out))
        out = offset_ns_ > 0 ? INT64_MAX : INT64_MIN;
      return out;
    };
    int64_t stamp = shifted(raw);
    // The valid rows read ahead (up to kLookahead), their file stamps.
    int64_t next_raw[kLookahead];
    int n = 0;
    for (int k = 0; k < pending_size_ && n < kLookahead; ++k) {
      const Pending& p = pending_[(pending_head_ + k) % kRing];
      if (!p.reason) next_raw[n++] = p.stamp;
    }
    auto ahead = [&](int k) { return shifted(next_raw[k]); };
    if (have_last_ && stamp <= last_stamp_ns_) {
      const bool dup = stamp == last_stamp_ns_;
      // A clock jump back: the rows that follow increase from this one and
      // stay before the last accepted stamp, over more than kLookahead steps.
      const int64_t step = NominalStep();
      // In double: stamps are user input, their differences may not fit int64.
      bool jump = !dup && n == kLookahead &&
                  double(last_stamp_ns_) - double(stamp) > double(kLookahead) * step;
      for (int k = 0; jump && k < n; ++k)
        jump = ahead(k) > (k ? ahead(k - 1) : stamp) && ahead(k) < last_stamp_ns_;
      int64_t shift = 0, offset = 0;
      jump = jump && !__builtin_sub_overflow(last_stamp_ns_, stamp, &shift) &&
             !__builtin_add_overflow(shift, step, &shift) &&
             !__builtin_add_overflow(offset_ns_, shift, &offset);
      if (jump) {
        rejections->Add("clock_jump_realigned", file_name_, row_line_, "stamp_ns",
                        std::to_string(stamp) + " is " +
                            std::to_string((shift - step) * 1e-9) +
                            " s before the previous stamp and the next rows agree: "
                            "a clock jump; later stamps shifted by +" +
                            std::to_string(shift * 1e-9) + " s");
        offset_ns_ = offset;
        stamp = shifted(raw);
      } else {
        rejections->Add(dup ? "duplicate_stamp" : "stamp_out_of_order", file_name_,
                        row_line_, "stamp_ns",
                        std::to_string(stamp) + (dup ? " repeats" : " is before") +
                            " the previous stamp " + std::to_string(last_stamp_ns_));
        continue;
      }
    } else if (n > 0) {
      // A lone outlier ahead: most of the following rows fit before it (and
      // after the last accepted stamp).
      int between = 0;
      for (int k = 0; k < n; ++k)
        between += ahead(k) < stamp && (!have_last_ || ahead(k) > last_stamp_ns_);
      if (2 * between > n) {
        rejections->Add("stamp_outlier", file_name_, row_line_, "stamp_ns",
                        std::to_string(stamp) + " is after " + std::to_string(between) +
                            " of the next " + std::to_string(n) +
                            " rows' stamps: a lone bad stamp");
        continue;
      }
    }
    fields->clear();
    const std::string_view line = current_;
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      fields->push_back(line.substr(start, comma == std::string_view::npos
                                               ? std::string_view::npos
                                               : comma - start));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    *stamp_ns = stamp;
    return true;
  }
}

}  // namespace feeler::io
