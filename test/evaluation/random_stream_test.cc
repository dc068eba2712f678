// The wall sampling's random stream (src/evaluation/random_stream.h) gives
// the numbers of std::mt19937_64 and std::uniform_real_distribution(0, 1),
// bit for bit, across discards of every length around the state's 312.
#include "../../src/evaluation/random_stream.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

namespace feeler::evaluation::internal {
namespace {

TEST(RandomStream, SameNumbersAsTheStandardEngine) {
  for (const uint64_t seed : {uint64_t{1}, uint64_t{0}, uint64_t{12345678901234567ULL}}) {
    std::mt19937_64 reference(seed);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    RandomStream stream(seed);
    // Raw numbers, uniform doubles and discards interleaved; the discard
    // lengths cross the 312-number blocks at every offset.
    uint64_t skip = 0;
    for (int round = 0; round < 2000; ++round) {
      ASSERT_EQ(stream.Next(), reference()) << "seed " << seed << " round " << round;
      const double u = stream.Uniform01();
      ASSERT_EQ(u, u01(reference)) << "seed " << seed << " round " << round;
      ASSERT_GE(u, 0.0);
      ASSERT_LT(u, 1.0);
      skip = (skip * 7 + 13) % 700;
      stream.Discard(skip);
      reference.discard(skip);
    }
  }
}

// The branch-free conversion rounds as static_cast<double> does: at the
// halfway points and their neighbours (ties to even) where the 53-bit
// mantissa ends, across the top bit and at both ends of the range, and on
// random numbers. Exact equality: both are one rounding of the same value.
TEST(RandomStream, ToDoubleRoundsAsTheConversion) {
  std::vector<uint64_t> xs = {0,
                              1,
                              2,
                              0xFFFFFFFFULL,
                              0x100000000ULL,
                              ~uint64_t{0},
                              ~uint64_t{0} - 1,
                              uint64_t{1} << 63,
                              (uint64_t{1} << 63) - 1,
                              (uint64_t{1} << 53) + 1};
  for (int shift = 0; shift < 64; ++shift)
    for (const uint64_t m : {uint64_t{0x401}, uint64_t{0x400}, uint64_t{0x3FF},
                             uint64_t{0xC00}, uint64_t{0xBFF}, uint64_t{0xC01}}) {
      const uint64_t base = ~uint64_t{0} << shift;
      xs.push_back(base | m);
      xs.push_back((base >> 1) | m);
      xs.push_back((uint64_t{1} << 63) | (uint64_t{0x5A5A5A5A5A5A5000ULL} >> shift) | m);
    }
  std::mt19937_64 random(7);
  for (int i = 0; i < 100000; ++i) xs.push_back(random());
  for (const uint64_t x : xs)
    ASSERT_EQ(RandomStream::ToDouble(x), static_cast<double>(x)) << x;
}

}  // namespace
}  // namespace feeler::evaluation::internal
