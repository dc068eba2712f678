// libFuzzer: the haptic frame parser (45 characters of digits) and its messages.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "feeler/sensors/haptic_frame.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  feeler::sensors::RawHapticFrame f;
  const feeler::sensors::FrameLimits limits;
  int bad_index = -1;
  const feeler::sensors::FrameError e =
      feeler::sensors::ParseHapticFrame(text, limits, &f, &bad_index);
  if (e != feeler::sensors::FrameError::kNone)
    (void)feeler::sensors::DescribeFrameError(text, limits, e, bad_index);
  (void)feeler::sensors::FrameErrorName(e);
  return 0;
}
