#include "feeler/evaluation/error_accumulator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace feeler::evaluation {
namespace {

// The nearest-rank value of rank round(q (n − 1)) of `v`, by sorting.
double SortedQuantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))];
}

// Contact errors: log-normal about 1 mm, from 10 µm to ~30 mm (fixed seed).
std::vector<double> Errors(size_t n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::lognormal_distribution<double> d(std::log(1e-3), 0.8);
  std::vector<double> v(n);
  for (double& x : v) x = d(rng);
  return v;
}

TEST(ErrorAccumulator, QuantilesAreExactWhileEveryValueIsHeld) {
  const std::vector<double> v = Errors(ErrorAccumulator::kExactValues, 3);
  ErrorAccumulator a;
  for (double x : v) a.Add(x);
  ASSERT_TRUE(a.exact());
  for (double q : {0.0, 0.25, 0.5, 0.95, 0.99, 1.0})
    EXPECT_EQ(a.Quantile(q), SortedQuantile(v, q)) << q;
}

TEST(ErrorAccumulator, QuantilesStayWithinTheStatedRelativeBoundBeyondTheHeldValues) {
  // 12× the held values: the histogram regime.
  const std::vector<double> v = Errors(100000, 5);
  ErrorAccumulator a;
  for (double x : v) a.Add(x);
  ASSERT_FALSE(a.exact());
  std::vector<double> sorted = v;
  std::sort(sorted.begin(), sorted.end());
  double worst = 0.0;
  for (int64_t k = 0; k < static_cast<int64_t>(sorted.size()); k += 97) {
    const double exact = sorted[static_cast<size_t>(k)];
    worst = std::max(worst, std::abs(a.AtRank(k) - exact) / exact);
  }
  // The bound of the header, 1/2048 (a bin's half-width over its lower
  // edge); the bins' edges and midpoints are exact in double.
  EXPECT_LE(worst, 1.0 / 2048);
  // Not exact (the check above could fail): some error, about half the bound.
  EXPECT_GT(worst, 1.0 / 8192);
  for (double q : {0.5, 0.95, 0.99})
    EXPECT_NEAR(a.Quantile(q), SortedQuantile(v, q), SortedQuantile(v, q) / 2048) << q;
  EXPECT_EQ(a.AtRank(0), sorted.front());  // Clamped to the exact extremes.
  EXPECT_EQ(a.AtRank(int64_t(v.size()) - 1), sorted.back());
}

TEST(ErrorAccumulator, CountRmsAndMaximumStayExact) {
  const std::vector<double> v = Errors(50000, 7);
  ErrorAccumulator a;
  double ss = 0.0;
  for (double x : v) {
    a.Add(x);
    ss += x * x;  // The same sum in the same order.
  }
  EXPECT_EQ(a.count(), 50000);
  EXPECT_EQ(a.rms(), std::sqrt(ss / v.size()));
  EXPECT_EQ(a.max(), *std::max_element(v.begin(), v.end()));
}

TEST(ErrorAccumulator, ValuesOutsideTheOctavesComeOutAsTheExtremes) {
  ErrorAccumulator a;
  for (size_t i = 0; i <= ErrorAccumulator::kExactValues; ++i) a.Add(1e-3);
  a.Add(0.0);
  a.Add(1e9);
  ASSERT_FALSE(a.exact());
  EXPECT_EQ(a.AtRank(0), 0.0);
  EXPECT_EQ(a.AtRank(a.count() - 1), 1e9);
  EXPECT_NEAR(a.Quantile(0.5), 1e-3, 1e-3 / 2048);
}

TEST(ErrorAccumulator, RanksBelowAndAboveTheOctavesComeOutAsTheExtremes) {
  // Two values under 2^-40 and two at or over 2^23, after the spill: ranks 1
  // and n − 2 fall in the counts below and above the histogram (ranks 0 and
  // n − 1 are the exact extremes and do not reach them).
  ErrorAccumulator a;
  for (size_t i = 0; i <= ErrorAccumulator::kExactValues; ++i) a.Add(1e-3);
  ASSERT_FALSE(a.exact());
  for (double v : {0.0, 1e-15, 1e9, 2e9}) a.Add(v);
  EXPECT_EQ(a.AtRank(1), 0.0);
  EXPECT_EQ(a.AtRank(a.count() - 2), 2e9);
  EXPECT_NEAR(a.AtRank(2), 1e-3, 1e-3 / 2048);
  EXPECT_NEAR(a.AtRank(a.count() - 3), 1e-3, 1e-3 / 2048);
}

TEST(ErrorAccumulator, EmptyGivesZeros) {
  const ErrorAccumulator a;
  EXPECT_EQ(a.count(), 0);
  EXPECT_EQ(a.rms(), 0.0);
  EXPECT_EQ(a.max(), 0.0);
  EXPECT_EQ(a.Quantile(0.5), 0.0);
}

}  // namespace
}  // namespace feeler::evaluation
