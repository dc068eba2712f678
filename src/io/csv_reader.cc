#include "feeler/io/csv_reader.h"

#include <charconv>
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
  have_last_ = true;
  last_stamp_ns_ = stamp_ns;
}

bool CsvReader::Next(int64_t* stamp_ns, std::vector<std::string_view>* fields,
                     RejectionLog* rejections) {
  std::string_view line;
  while (true) {
    long_line_.clear();
    if (!ReadLine(&line)) return false;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.empty()) continue;  // Blank lines carry nothing: not an error.
    if (line.size() >= kMaxLineBytes) {
      rejections->Add("line_too_long", file_name_, line_, "", "line longer than 1 MiB");
      continue;
    }
    fields->clear();
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      fields->push_back(line.substr(start, comma == std::string_view::npos
                                               ? std::string_view::npos
                                               : comma - start));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    if (fields->size() != num_columns_) {
      rejections->Add("column_count", file_name_, line_, "",
                      std::to_string(fields->size()) + " columns, expected " +
                          std::to_string(num_columns_));
      continue;
    }
    int64_t stamp;
    if (!ParseInt64((*fields)[0], &stamp)) {
      rejections->Add("bad_stamp", file_name_, line_, "stamp_ns",
                      "'" + Printable((*fields)[0]) + "' is not an integer");
      continue;
    }
    if (have_last_ && stamp <= last_stamp_ns_) {
      const bool dup = stamp == last_stamp_ns_;
      rejections->Add(dup ? "duplicate_stamp" : "stamp_out_of_order", file_name_, line_,
                      "stamp_ns",
                      std::to_string(stamp) + (dup ? " repeats" : " is before") +
                          " the previous stamp " + std::to_string(last_stamp_ns_));
      continue;
    }
    *stamp_ns = stamp;
    return true;
  }
}

}  // namespace feeler::io
