// libFuzzer: the streaming haptic decoder. Each input line is one frame; its
// stamp steps by a signed amount taken from the line's first byte, scaled up
// to 2^56 ns so that stamps also span beyond the int64 range.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "feeler/common/stamp.h"
#include "feeler/sensors/haptic_decoder.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using feeler::sensors::HapticDecoder;
  HapticDecoder::Options o =
      HapticDecoder::Options::FromConfig(feeler::config::SystemConfig());
  o.bias_samples = 2;
  o.filter = size % 2 == 0;
  o.rezero_on_reset = size % 3 == 0;
  HapticDecoder d(o);
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  int64_t stamp_ns = 1;
  feeler::sensors::HapticSample s;
  size_t begin = 0;
  while (begin < text.size()) {
    size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(begin, end - begin);
    begin = end + 1;
    const int8_t step = line.empty() ? 1 : static_cast<int8_t>(line[0]);
    const int64_t scale = int64_t{1} << (static_cast<uint8_t>(step) % 57);
    int64_t next = 0;
    if (__builtin_mul_overflow(int64_t{step}, scale, &next) ||
        __builtin_add_overflow(stamp_ns, next, &next))
      next = stamp_ns;
    stamp_ns = next;
    d.Push(stamp_ns, line);
    while (d.Pop(&s)) {
    }
  }
  std::string error;
  d.Finish(&error);
  while (d.Pop(&s)) {
  }
  return 0;
}
