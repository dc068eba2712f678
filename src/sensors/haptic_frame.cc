#include "feeler/sensors/haptic_frame.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace feeler::sensors {
namespace {

inline int32_t Digits(const char* p, int n) {
  int32_t v = 0;
  for (int i = 0; i < n; ++i) v = v * 10 + (p[i] - '0');
  return v;
}

std::string_view StripCr(std::string_view text) {
  if (!text.empty() && text.back() == '\r') text.remove_suffix(1);
  return text;
}

}  // namespace

const char* FrameErrorName(FrameError e) {
  switch (e) {
    case FrameError::kNone:
      return "ok";
    case FrameError::kLength:
      return "frame_length";
    case FrameError::kNonDigit:
      return "frame_non_digit";
    case FrameError::kChannelRange:
      return "frame_channel_range";
    case FrameError::kTicksRange:
      return "frame_ticks_range";
    case FrameError::kResetFlag:
      return "frame_reset_flag";
  }
  return "unknown";
}

FrameError ParseHapticFrame(std::string_view text, const FrameLimits& limits,
                            RawHapticFrame* out, int* bad_index) noexcept {
  text = StripCr(text);
  if (text.size() != kHapticFrameLength) {
    if (bad_index) *bad_index = static_cast<int>(text.size());
    return FrameError::kLength;
  }
  const char* p = text.data();
  // Positions 0..43 are digits; 44 is the flag, checked separately.
  for (int i = 0; i < kHapticFrameLength - 1; ++i) {
    if (static_cast<unsigned>(p[i] - '0') > 9u) {
      if (bad_index) *bad_index = i;
      return FrameError::kNonDigit;
    }
  }
  if (p[44] != '0' && p[44] != '1') {
    if (bad_index) *bad_index = 44;
    return static_cast<unsigned>(p[44] - '0') > 9u ? FrameError::kNonDigit
                                                   : FrameError::kResetFlag;
  }
  const int32_t max_abs_counts =
      static_cast<int32_t>(std::floor(limits.adc_range_v / kVoltsPerCount + 1e-9));
  const int32_t zero_counts = static_cast<int32_t>(kVoltsOffset / kVoltsPerCount);
  for (int c = 0; c < kNumFtChannels; ++c) {
    const int32_t f = Digits(p + 6 * c, 6);
    if (f - zero_counts > max_abs_counts || zero_counts - f > max_abs_counts) {
      if (bad_index) *bad_index = c;
      return FrameError::kChannelRange;
    }
    out->channel_field[c] = f;
  }
  out->ticks1 = Digits(p + 36, 4) - kTicksOffset;
  out->ticks2 = Digits(p + 40, 4) - kTicksOffset;
  if (out->ticks1 < limits.ticks_min || out->ticks1 > limits.ticks_max) {
    if (bad_index) *bad_index = 1;
    return FrameError::kTicksRange;
  }
  if (out->ticks2 < limits.ticks_min || out->ticks2 > limits.ticks_max) {
    if (bad_index) *bad_index = 2;
    return FrameError::kTicksRange;
  }
  out->reset = p[44] == '1';
  return FrameError::kNone;
}

std::string DescribeFrameError(std::string_view text, const FrameLimits& limits,
                               FrameError e, int bad_index) {
  text = StripCr(text);
  std::ostringstream s;
  switch (e) {
    case FrameError::kNone:
      return "ok";
    case FrameError::kLength:
      s << "frame has " << text.size() << " characters, expected " << kHapticFrameLength;
      break;
    case FrameError::kNonDigit: {
      const unsigned char ch = bad_index >= 0 && bad_index < static_cast<int>(text.size())
                                   ? text[bad_index]
                                   : '?';
      s << "character " << bad_index << " is ";
      if (ch >= 32 && ch < 127)
        s << "'" << ch << "'";
      else
        s << "byte 0x" << std::hex << static_cast<int>(ch) << std::dec;
      s << ", expected a digit";
      break;
    }
    case FrameError::kChannelRange: {
      const int c = bad_index;
      const double v = Digits(text.data() + 6 * c, 6) * kVoltsPerCount - kVoltsOffset;
      s << "CH" << c + 1 << " = " << v << " V is outside +-" << limits.adc_range_v
        << " V";
      break;
    }
    case FrameError::kTicksRange: {
      const int t = Digits(text.data() + (bad_index == 1 ? 36 : 40), 4) - kTicksOffset;
      s << "motor " << bad_index << " ticks " << t << " outside [" << limits.ticks_min
        << ", " << limits.ticks_max << "]";
      break;
    }
    case FrameError::kResetFlag:
      s << "reset flag is '" << text[44] << "', expected 0 or 1";
      break;
  }
  return s.str();
}

void EncodeHapticFrame(const std::array<double, kNumFtChannels>& volts, int ticks1,
                       int ticks2, bool reset, const FrameLimits& limits, char* out) {
  const double vmax =
      std::floor(limits.adc_range_v / kVoltsPerCount + 1e-9) * kVoltsPerCount;
  for (int c = 0; c < kNumFtChannels; ++c) {
    double v = std::isfinite(volts[c]) ? volts[c] : 0.0;
    v = std::clamp(v, -vmax, vmax);
    int32_t f = static_cast<int32_t>(std::lround((v + kVoltsOffset) / kVoltsPerCount));
    f = std::clamp(f, 0, 999999);
    for (int i = 5; i >= 0; --i) {
      out[6 * c + i] = static_cast<char>('0' + f % 10);
      f /= 10;
    }
  }
  const int t[2] = {std::clamp(ticks1, limits.ticks_min, limits.ticks_max),
                    std::clamp(ticks2, limits.ticks_min, limits.ticks_max)};
  for (int m = 0; m < 2; ++m) {
    int f = std::clamp(t[m] + kTicksOffset, 0, 9999);
    for (int i = 3; i >= 0; --i) {
      out[36 + 4 * m + i] = static_cast<char>('0' + f % 10);
      f /= 10;
    }
  }
  out[44] = reset ? '1' : '0';
}

std::string EncodeHapticFrame(const std::array<double, kNumFtChannels>& volts, int ticks1,
                              int ticks2, bool reset, const FrameLimits& limits) {
  std::string s(kHapticFrameLength, '0');
  EncodeHapticFrame(volts, ticks1, ticks2, reset, limits, s.data());
  return s;
}

}  // namespace feeler::sensors
