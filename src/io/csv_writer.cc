#include "feeler/io/csv_writer.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>

namespace feeler::io {
namespace {

constexpr std::size_t kBufferBytes = 1 << 16;
// The longest number a field can take: %.{17}f of ±1.8e308 is 327 characters.
constexpr std::size_t kMaxNumberChars = 352;
constexpr int kMaxPrecision = 17;

int ClampPrecision(int p) { return p < 0 ? 0 : (p > kMaxPrecision ? kMaxPrecision : p); }

// Exact powers of ten (10^22 is the largest a double holds exactly).
constexpr double kPow10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                               1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                               1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
constexpr uint64_t kIntPow10[16] = {1ull,
                                    10ull,
                                    100ull,
                                    1000ull,
                                    10000ull,
                                    100000ull,
                                    1000000ull,
                                    10000000ull,
                                    100000000ull,
                                    1000000000ull,
                                    10000000000ull,
                                    100000000000ull,
                                    1000000000000ull,
                                    10000000000000ull,
                                    100000000000000ull,
                                    1000000000000000ull};

// round(a · 10^k) to an integer as the exact decimal rounding of a would
// give it, for a > 0 and |k| <= 22. 10^k is exact, so the product (or the
// quotient by 10^-k) is the real one rounded once: off by at most half an
// ulp, a relative 2^-53. Where that error could move it across a rounding
// boundary (its fraction within two such errors of one half), or the result
// is too large to hold its fraction, false: the caller takes std::to_chars,
// whose decimal expansion is exact.
bool RoundScaled(double a, int k, uint64_t* out) {
  const double x = k >= 0 ? a * kPow10[k] : a / kPow10[-k];
  if (!(x < 0x1p52)) return false;
  const uint64_t integer = static_cast<uint64_t>(x);  // floor: x >= 0
  const double whole = static_cast<double>(integer);
  const double frac = x - whole;  // Exact: x and its floor share the exponent.
  if (std::abs(frac - 0.5) <= x * 0x1p-51) return false;
  *out = integer + (frac > 0.5 ? 1 : 0);
  return true;
}

// The decimal digits of v (no sign), right-aligned to end at `end`, at least
// `min_digits` of them (zero-padded). Returns the first.
char* DigitsBackward(uint64_t v, char* end, int min_digits) {
  char* p = end;
  while (v != 0 || min_digits > 0) {
    *--p = static_cast<char>('0' + v % 10);
    v /= 10;
    --min_digits;
  }
  return p;
}

// printf's %.{decimals}f of v, for the values RoundScaled takes; null when it
// does not (the caller falls back to std::to_chars). `p` has room for 64
// characters.
char* FormatFixed(char* p, double v, int decimals) {
  if (!std::isfinite(v) || decimals > 15) return nullptr;
  uint64_t m;
  if (!RoundScaled(std::abs(v), decimals, &m)) return nullptr;
  if (std::signbit(v)) *p++ = '-';
  char digits[32];
  char* const end = digits + sizeof(digits);
  const char* first = DigitsBackward(m, end, decimals + 1);
  const std::size_t integer = static_cast<std::size_t>(end - first) - decimals;
  std::memcpy(p, first, integer);
  p += integer;
  if (decimals > 0) {
    *p++ = '.';
    std::memcpy(p, first + integer, decimals);
    p += decimals;
  }
  return p;
}

// printf's %.{digits}g of v (digits 1…15), for a finite non-zero v within
// 1e-300…1e300 whose rounding RoundScaled can decide; null otherwise. The
// exponent X is the one of the e style after rounding to `digits`
// significant digits: the integer m = round(|v| · 10^(digits−1−X)) has
// exactly `digits` digits. The f style (digits > X >= −4) then writes m with
// digits−1−X decimals, the e style m as d.ddd, both without trailing zeros
// (nor the point when no decimal is left).
char* FormatGeneral(char* p, double v, int digits) {
  if (digits < 1 || digits > 15 || !std::isfinite(v) || v == 0.0) return nullptr;
  const double a = std::abs(v);
  if (!(a > 1e-300 && a < 1e300)) return nullptr;
  // a in [2^b, 2^(b+1)) (a normal number: a > 1e-300), and an estimate of
  // floor(log10(a)) from it, floor(b · log10 2) (78913 / 2^18 ≈ log10 2, exact
  // for |b| < 1700), off by at most one; the loop corrects it.
  uint64_t bits;
  std::memcpy(&bits, &a, sizeof(bits));
  const int b = static_cast<int>((bits >> 52) & 0x7FF) - 1023;
  int x = b >= 0 ? (b * 78913) >> 18 : -((-b * 78913 + (1 << 18) - 1) >> 18);
  uint64_t m = 0;
  for (int tries = 0;; ++tries) {
    const int k = digits - 1 - x;
    if (tries > 3 || k > 22 || k < -22 || !RoundScaled(a, k, &m)) return nullptr;
    if (m >= kIntPow10[digits])
      ++x;
    else if (m < kIntPow10[digits - 1])
      --x;
    else
      break;
  }
  if (std::signbit(v)) *p++ = '-';
  char buf[32];
  char* const end = buf + sizeof(buf);
  const char* first = DigitsBackward(m, end, digits);  // exactly `digits` digits
  // Trailing zeros of the significand are not written.
  int significant = digits;
  while (significant > 1 && first[significant - 1] == '0') --significant;
  if (x >= -4 && x < digits) {
    if (x >= 0) {
      const int integer = x + 1;  // <= digits
      std::memcpy(p, first, integer);
      p += integer;
      if (significant > integer) {
        *p++ = '.';
        std::memcpy(p, first + integer, significant - integer);
        p += significant - integer;
      }
    } else {
      *p++ = '0';
      *p++ = '.';
      for (int z = -1; z > x; --z) *p++ = '0';
      std::memcpy(p, first, significant);
      p += significant;
    }
    return p;
  }
  *p++ = first[0];
  if (significant > 1) {
    *p++ = '.';
    std::memcpy(p, first + 1, significant - 1);
    p += significant - 1;
  }
  *p++ = 'e';
  *p++ = x < 0 ? '-' : '+';
  const int ax = x < 0 ? -x : x;
  if (ax >= 100) *p++ = static_cast<char>('0' + ax / 100);
  *p++ = static_cast<char>('0' + ax / 10 % 10);
  *p++ = static_cast<char>('0' + ax % 10);
  return p;
}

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

// Fixed and General write the common values (a few significant digits,
// moderate magnitudes) by integer arithmetic, several times faster than
// std::to_chars with a precision, and hand the rest (ties within the double's
// rounding error, NaN, infinities, extreme magnitudes, high precisions) to
// it: the text is the same either way.
CsvWriter& CsvWriter::Fixed(double v, int decimals) {
  decimals = ClampPrecision(decimals);
  char* p = Room(kMaxNumberChars);
  char* end = FormatFixed(p, v, decimals);
  if (end == nullptr)
    end = std::to_chars(p, buffer_.data() + buffer_.size(), v, std::chars_format::fixed,
                        decimals)
              .ptr;
  Commit(end);
  return *this;
}

CsvWriter& CsvWriter::General(double v, int digits) {
  digits = ClampPrecision(digits);
  char* p = Room(kMaxNumberChars);
  char* end = FormatGeneral(p, v, digits == 0 ? 1 : digits);
  if (end == nullptr)
    end = std::to_chars(p, buffer_.data() + buffer_.size(), v, std::chars_format::general,
                        digits)
              .ptr;
  Commit(end);
  return *this;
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
