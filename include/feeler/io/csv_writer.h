// Buffered writing of delimited text rows (CSV, TUM trajectories) with
// std::to_chars: locale-independent, the same text as printf's %d, %.Nf and
// %.Ng (to_chars with a precision is specified as printf with that format), at
// several times printf's speed. Write errors are not lost: Close() reports the
// first one with the file's path.
#pragma once

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace feeler::io {

class CsvWriter {
 public:
  /// `separator` goes between the fields of a row (',' for CSV, ' ' for TUM).
  explicit CsvWriter(char separator = ',');
  ~CsvWriter();  ///< Closes the file; an error then is lost: call Close().
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;

  /// Creates (truncates) `path` and writes `header` as its first line unless it
  /// is empty. False with "PATH: cannot create the file" in `error`, or with
  /// the error of closing the file this writer had open.
  bool Open(const std::string& path, std::string_view header, std::string* error);
  bool is_open() const { return file_ != nullptr; }
  const std::string& path() const { return path_; }

  /// Precisions are clamped to 0…17 (17 significant digits already read
  /// back exactly).
  CsvWriter& Int(int64_t v);                 ///< %lld
  CsvWriter& Fixed(double v, int decimals);  ///< %.{decimals}f
  CsvWriter& General(double v, int digits);  ///< %.{digits}g
  CsvWriter& Shortest(double v);        ///< The shortest text that reads back exactly.
  CsvWriter& Text(std::string_view s);  ///< Verbatim (no quoting).
  /// Ends the row ('\n'); the next field starts a new row.
  void EndRow();

  /// Writes out the buffer (the file stays open). False once a write failed.
  bool Flush();
  /// Flushes and closes. False, with the path and reason in `error`, if any
  /// write since Open failed (disk full, I/O error).
  bool Close(std::string* error);

 private:
  char* Room(std::size_t n);  // starts a field; flushes if fewer than n bytes free
  // A number of at most `room` characters, by std::to_chars(…, args...).
  template <typename... Args>
  CsvWriter& Put(std::size_t room, const Args&... args);
  void Commit(char* end) { used_ = static_cast<std::size_t>(end - buffer_.data()); }

  char separator_;
  std::FILE* file_ = nullptr;
  std::string path_;
  std::vector<char> buffer_;
  std::size_t used_ = 0;
  bool row_start_ = true;
  bool failed_ = false;
  int failed_errno_ = 0;  // errno of the first failed write

  void Fail() {
    if (!failed_) failed_errno_ = errno;
    failed_ = true;
  }
};

}  // namespace feeler::io
