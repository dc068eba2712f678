// A streaming reader of the log's CSV files (LOG_FORMAT.md): one header line
// with exact column names, then rows of comma-separated fields, the first an
// int64 `stamp_ns`. Reads through a fixed buffer, so memory does not grow with
// the file; fields are string_views into that buffer, valid until the next call.
//
// Rows are checked here for what every file shares: the column count, a
// parseable stamp, and stamps that increase strictly (a stamp equal to the last
// accepted one (see Accept) is `duplicate_stamp`, a smaller one `stamp_out_of_order`). A
// bad row is counted in the RejectionLog with file, line and field and skipped; the rows
// around it are still returned.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "feeler/io/rejection_log.h"

namespace feeler::io {

class CsvReader {
 public:
  CsvReader() = default;
  ~CsvReader();
  CsvReader(const CsvReader&) = delete;
  CsvReader& operator=(const CsvReader&) = delete;

  /// Opens `path` and checks its header against `columns`. False with a
  /// one-line `*error` ("mocap.csv: cannot open", "...: header is 'a,b', expected
  /// 'stamp_ns,x,...'") on failure.
  bool Open(const std::string& path, const std::vector<std::string>& columns,
            std::string* error);

  /// The next valid row: `stamp_ns` and the fields (fields[0] is the stamp text).
  /// Invalid rows are counted in `rejections` and skipped. False at the end.
  bool Next(int64_t* stamp_ns, std::vector<std::string_view>* fields,
            RejectionLog* rejections);

  /// Marks the row last returned as valid: later stamps are checked against it.
  /// A row whose payload turns out bad does not move the order check.
  void Accept(int64_t stamp_ns);

  /// Line number (1-based) of the row last returned.
  int64_t line() const { return line_; }
  const std::string& file_name() const { return file_name_; }
  /// Bytes read so far and the file size (for progress).
  int64_t bytes_read() const { return bytes_read_; }
  int64_t file_size() const { return file_size_; }

 private:
  bool ReadLine(std::string_view* line);

  std::FILE* file_ = nullptr;
  std::string file_name_;
  size_t num_columns_ = 0;
  std::unique_ptr<char[]> buf_;
  size_t buf_cap_ = 0, buf_begin_ = 0, buf_end_ = 0;
  bool eof_ = false;
  std::string long_line_;  ///< Only for lines longer than the buffer.
  int64_t line_ = 0;
  int64_t bytes_read_ = 0, file_size_ = 0;
  bool have_last_ = false;
  int64_t last_stamp_ns_ = 0;
};

/// Parses a whole field as int64 / double. False on empty, trailing junk, NaN
/// text is accepted for doubles only if `allow_nan`.
bool ParseInt64(std::string_view s, int64_t* v);
bool ParseDouble(std::string_view s, double* v, bool allow_nan = false);

}  // namespace feeler::io
