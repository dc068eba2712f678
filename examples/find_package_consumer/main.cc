// Decodes one haptic frame with an installed feeler and prints Γ and θ.
#include <cstdio>

#include "feeler/config/system_config.h"
#include "feeler/sensors/haptic_decoder.h"

int main() {
  feeler::config::SystemConfig config;
  auto options = feeler::sensors::HapticDecoder::Options::FromConfig(config);
  options.bias_samples = 1;
  feeler::sensors::HapticDecoder decoder(options);
  decoder.Push(1, "250000250000250000250000250000250000304830480");
  decoder.Push(2, "260000230000255000250000250000250000407230480");
  feeler::sensors::HapticSample s;
  while (decoder.Pop(&s))
    std::printf("stamp %lld gamma %.5f N*m theta1 %.4f rad\n",
                static_cast<long long>(s.stamp_ns), s.gamma(), s.theta1);
  return 0;
}
