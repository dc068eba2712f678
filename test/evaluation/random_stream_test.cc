// The wall sampling's random stream (src/evaluation/random_stream.h) gives
// the numbers of std::mt19937_64 and std::uniform_real_distribution(0, 1),
// bit for bit, across discards of every length around the state's 312.
#include "../../src/evaluation/random_stream.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>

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

}  // namespace
}  // namespace feeler::evaluation::internal
