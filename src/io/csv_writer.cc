#include "feeler/io/csv_writer.h"

#include <cerrno>
#include <charconv>
#include <cstring>

namespace feeler::io {
namespace {

constexpr std::size_t kBufferBytes = 1 << 16;
// The longest number a field can take: %.{17}f of ±1.8e308 is 327 characters.
constexpr std::size_t kMaxNumberChars = 352;
constexpr int kMaxPrecision = 17;

int ClampPrecision(int p) { return p < 0 ? 0 : (p > kMaxPrecision ? kMaxPrecision : p); }

}  // namespace

CsvWriter::CsvWriter(char separator) : separator_(separator), buffer_(kBufferBytes) {}

CsvWriter::~CsvWriter() {
  std::string ignored;
  if (file_) Close(&ignored);
}

bool CsvWriter::Open(const std::string& path, std::string_view header,
                     std::string* error) {
  if (file_ && !Close(error)) return false;
  path_ = path;
  used_ = 0;
  row_start_ = true;
  failed_ = false;
  failed_errno_ = 0;
  file_ = std::fopen(path.c_str(), "wb");
  if (!file_) {
    *error = path + ": cannot create the file (" + std::strerror(errno) + ")";
    return false;
  }
  if (!header.empty()) {
    Text(header);
    EndRow();
  }
  return true;
}

char* CsvWriter::Room(std::size_t n) {
  if (buffer_.size() - used_ < n + 2) Flush();
  if (!row_start_) buffer_[used_++] = separator_;
  row_start_ = false;
  return buffer_.data() + used_;
}

template <typename... Args>
CsvWriter& CsvWriter::Put(std::size_t room, const Args&... args) {
  char* p = Room(room);
  Commit(std::to_chars(p, buffer_.data() + buffer_.size(), args...).ptr);
  return *this;
}

CsvWriter& CsvWriter::Int(int64_t v) { return Put(24, v); }

CsvWriter& CsvWriter::Fixed(double v, int decimals) {
  return Put(kMaxNumberChars, v, std::chars_format::fixed, ClampPrecision(decimals));
}

CsvWriter& CsvWriter::General(double v, int digits) {
  return Put(kMaxNumberChars, v, std::chars_format::general, ClampPrecision(digits));
}

CsvWriter& CsvWriter::Shortest(double v) { return Put(kMaxNumberChars, v); }

CsvWriter& CsvWriter::Text(std::string_view s) {
  if (s.size() + 2 > buffer_.size()) {  // longer than the buffer: write through
    Room(0);
    Flush();
    if (file_ && std::fwrite(s.data(), 1, s.size(), file_) != s.size()) Fail();
    return *this;
  }
  char* p = Room(s.size());
  std::memcpy(p, s.data(), s.size());
  Commit(p + s.size());
  return *this;
}

void CsvWriter::EndRow() {
  if (buffer_.size() - used_ < 1) Flush();
  buffer_[used_++] = '\n';
  row_start_ = true;
}

bool CsvWriter::Flush() {
  if (file_ && used_ > 0 && std::fwrite(buffer_.data(), 1, used_, file_) != used_) Fail();
  used_ = 0;
  return !failed_;
}

bool CsvWriter::Close(std::string* error) {
  if (!file_) return !failed_;
  Flush();
  if (std::fclose(file_) != 0) Fail();
  file_ = nullptr;
  if (failed_) *error = path_ + ": write failed (" + std::strerror(failed_errno_) + ")";
  return !failed_;
}

}  // namespace feeler::io
