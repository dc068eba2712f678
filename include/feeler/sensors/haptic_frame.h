// The 45-character haptic frame of topic /data_opencm (SYSTEM.md §4).
//
//   chars 0–35   six 6-digit fields, FT channels CH1…CH6: volts = field/10000 − 25
//   chars 36–39  motor 1 position: ticks = field − 1000
//   chars 40–43  motor 2 position: ticks = field − 1000
//   char  44     board reset flag, '0' or '1'
//
// ParseHapticFrame checks the frame and returns its raw fields; it never throws
// and never allocates. EncodeHapticFrame is the inverse, with the frame's own
// quantisation (0.1 mV per channel count, one tick per motor count).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>

namespace feeler::sensors {

inline constexpr int kHapticFrameLength = 45;
inline constexpr int kNumFtChannels = 6;
inline constexpr double kVoltsPerCount = 1e-4;  ///< volts = field · 1e-4 − 25.
inline constexpr double kVoltsOffset = 25.0;
inline constexpr int kTicksOffset = 1000;  ///< ticks = field − 1000.

// Why a frame was rejected. Stable names (FrameErrorName) appear in summaries.
enum class FrameError : uint8_t {
  kNone = 0,
  kLength,        ///< not 45 characters (after a trailing '\r' is removed)
  kNonDigit,      ///< a character other than 0–9
  kChannelRange,  ///< channel volts outside the ADC's range
  kTicksRange,    ///< motor ticks outside the configured range
  kResetFlag,     ///< last character neither '0' nor '1'
};
const char* FrameErrorName(FrameError e);

// The fields of a valid frame, before any calibration.
struct RawHapticFrame {
  std::array<int32_t, kNumFtChannels> channel_field{};  ///< 0…999999.
  int32_t ticks1 = 0;  ///< Motor 1 position (field − 1000).
  int32_t ticks2 = 0;  ///< Motor 2 position.
  bool reset = false;  ///< The board restarted before this frame.

  double volts(int channel) const {
    return channel_field[channel] * kVoltsPerCount - kVoltsOffset;
  }
};

// Limits that make a syntactically correct frame physically impossible.
struct FrameLimits {
  double adc_range_v = 10.24;  ///< |volts| must not exceed this.
  int ticks_min = 0;
  int ticks_max = 4095;
};

/// Parses and checks `text`. On success fills `*out` and returns kNone; on
/// failure returns the first rule broken, `*out` unspecified. If `bad_index` is
/// given it receives the character index (or field number) at fault.
FrameError ParseHapticFrame(std::string_view text, const FrameLimits& limits,
                            RawHapticFrame* out, int* bad_index = nullptr) noexcept;

/// A human-readable reason for a rejection, naming the field:
/// "frame has 44 characters, expected 45", "CH3 = 37.1 V is outside ±10.24 V".
std::string DescribeFrameError(std::string_view text, const FrameLimits& limits,
                               FrameError e, int bad_index);

/// Writes a frame from channel volts and motor ticks, rounding to the frame's
/// resolution and saturating at what the fields can hold (volts to
/// ±limits.adc_range_v, ticks to [ticks_min, ticks_max]). `out` must hold 45 chars.
void EncodeHapticFrame(const std::array<double, kNumFtChannels>& volts, int ticks1,
                       int ticks2, bool reset, const FrameLimits& limits, char* out);
std::string EncodeHapticFrame(const std::array<double, kNumFtChannels>& volts, int ticks1,
                              int ticks2, bool reset, const FrameLimits& limits);

}  // namespace feeler::sensors
