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
//
// Stamps are judged against their neighbours, so that one bad stamp costs one
// row, not the rest of the file: the reader looks `kLookahead` rows ahead.
// - A stamp later than the last accepted one but later also than most of the
//   rows that follow it (which fit between the two) is a lone outlier
//   (`stamp_outlier`, e.g. a digit appended): rejected.
// - A stamp before the last accepted one is `stamp_out_of_order`, unless the
//   rows after it agree with it (they increase from it and stay before the last
//   accepted stamp, over more than kLookahead nominal steps): then the clock
//   jumped back. The stream is re-aligned: this stamp and all later ones are
//   shifted so that the row follows the last accepted one by the stream's
//   nominal step (the median of its last steps); counted once as
//   `clock_jump_realigned` (an event, the rows are kept).
// - A forward jump that the following rows agree with is a gap: kept as it is.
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
  int64_t line() const { return row_line_; }
  /// Shift (ns) added to the file's stamps by the clock-jump re-alignments so far.
  int64_t stamp_offset_ns() const { return offset_ns_; }

  /// Rows looked ahead to judge a stamp.
  static constexpr int kLookahead = 4;
  const std::string& file_name() const { return file_name_; }
  /// Bytes read so far and the file size (for progress).
  int64_t bytes_read() const { return bytes_read_; }
  int64_t file_size() const { return file_size_; }

 private:
  // A row read ahead: its text (owned), line and parsed file stamp, or why it
  // is rejected (counted when it reaches the head, so that the rejection log
  // stays in line order).
  struct Pending {
    std::string text;
    int64_t line = 0;
    int64_t stamp = 0;
    const char* reason = nullptr;  ///< Null: a candidate row.
    const char* field = "";
    std::string detail;
  };
  static constexpr int kRing = 2 * kLookahead + 1;
  bool ReadLine(std::string_view* line);
  /// Reads the next non-blank line into the lookahead queue. False at the end.
  bool ReadAhead();
  int64_t NominalStep() const;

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
  // Lookahead ring and the row returned last.
  Pending pending_[kRing];
  int pending_head_ = 0, pending_size_ = 0, pending_valid_ = 0;
  std::string current_;
  int64_t row_line_ = 0;
  int64_t offset_ns_ = 0;
  int64_t steps_ns_[5] = {};  ///< The last accepted positive steps (ring).
  int num_steps_ = 0, step_head_ = 0;
};

/// Parses a whole field as int64 / double. False on empty, trailing junk, NaN
/// text is accepted for doubles only if `allow_nan`.
bool ParseInt64(std::string_view s, int64_t* v);
bool ParseDouble(std::string_view s, double* v, bool allow_nan = false);

}  // namespace feeler::io
