#include "feeler/ident/tf_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace feeler::ident {
namespace {

// Samples g on a log grid of `n` points in [w_lo, w_hi], with multiplicative
// complex noise (1 + ε), ε ~ N(0, noise²) in real and imaginary parts.
FrequencyResponse Sampled(const TransferFunction& g, double w_lo, double w_hi, int n,
                          double noise, uint64_t seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> nd(0.0, noise);
  FrequencyResponse frf;
  frf.method = "synthetic";
  for (int i = 0; i < n; ++i) {
    FrfPoint p;
    p.omega_rad_s = w_lo * std::pow(w_hi / w_lo, i / (n - 1.0));
    p.response = g.Evaluate(p.omega_rad_s) *
                 std::complex<double>(1.0 + (noise > 0 ? nd(gen) : 0.0),
                                      noise > 0 ? nd(gen) : 0.0);
    p.magnitude = std::abs(p.response);
    p.phase_rad = std::arg(p.response);
    p.coherence = 1.0;
    frf.points.push_back(p);
  }
  return frf;
}

TransferFunction SecondOrder(double wn, double zeta, double gain) {
  TransferFunction g;
  g.numerator = Eigen::VectorXd::Constant(1, gain * wn * wn);
  g.denominator = Eigen::Vector3d(1.0, 2 * zeta * wn, wn * wn);
  return g;
}

TEST(TfFit, RecoversTheMotorModelExactlyFromNoiseFreeData) {
  TransferFunction g;
  g.numerator = Eigen::Vector2d(-8.13, 1597.0);
  g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
  TfFitOptions o;
  o.numerator_order = 1;
  o.denominator_order = 2;
  TfFitResult r;
  std::string error;
  ASSERT_TRUE(FitTransferFunction(Sampled(g, 1.0, 190.0, 80, 0.0, 1), o, &r, &error))
      << error;
  // Exact data: SK converges to the true coefficients up to rounding.
  EXPECT_NEAR(r.model.numerator[0], -8.13, 1e-6);
  EXPECT_NEAR(r.model.numerator[1], 1597.0, 1e-5);
  EXPECT_NEAR(r.model.denominator[1], 68.11, 1e-6);
  EXPECT_NEAR(r.model.denominator[2], 1597.0, 1e-5);
  EXPECT_GT(r.fit_percent, 99.9999);
  ASSERT_EQ(r.modes.size(), 1u);
  EXPECT_NEAR(r.modes[0].natural_frequency_rad_s, std::sqrt(1597.0), 1e-6);
  ASSERT_EQ(r.zeros.size(), 1u);
  EXPECT_NEAR(r.zeros[0].real(), 1597.0 / 8.13, 1e-4);
}

TEST(TfFit, RecoversALightlyDampedResonanceFromNoisyData) {
  // Like the rod in air: ω_n = 60 rad/s, ζ = 0.05; Γ/θ = −c(s² + 2ζω s)/D(s).
  const double wn = 60.0, zeta = 0.05, c = 0.552;
  TransferFunction g;
  g.numerator = Eigen::Vector3d(-c, -c * 2 * zeta * wn, 0.0);
  g.denominator = Eigen::Vector3d(1.0, 2 * zeta * wn, wn * wn);
  TfFitOptions o;
  o.numerator_order = 2;
  o.denominator_order = 2;
  TfFitResult r;
  std::string error;
  // 2 % complex noise on 150 points, 3–190 rad/s: the statistical error of ω_n
  // is ~ζω_n·0.02/√(points in the peak) ≪ 1 %; ζ within 10 %.
  ASSERT_TRUE(FitTransferFunction(Sampled(g, 3.0, 190.0, 150, 0.02, 2), o, &r, &error))
      << error;
  ASSERT_EQ(r.modes.size(), 1u);
  EXPECT_NEAR(r.modes[0].natural_frequency_rad_s / wn, 1.0, 0.01);
  EXPECT_NEAR(r.modes[0].damping_ratio / zeta, 1.0, 0.10);
  EXPECT_GT(r.fit_percent, 95.0);
  EXPECT_GE(r.fit_percent, r.initial_fit_percent - 1e-9);
  std::cout << "rod-like fit: w_n = " << r.modes[0].natural_frequency_rad_s
            << " zeta = " << r.modes[0].damping_ratio << " fit = " << r.fit_percent
            << " % (linear start " << r.initial_fit_percent << " %)\n";
}

TEST(TfFit, SeparatesTwoModes) {
  // Two resonances 60 and 190 rad/s (ζ 0.05, 0.03): a 4-pole model.
  TransferFunction g;
  const auto d1 = Eigen::Vector3d(1.0, 2 * 0.05 * 60, 3600.0);
  const auto d2 = Eigen::Vector3d(1.0, 2 * 0.03 * 190, 190.0 * 190.0);
  g.denominator = Eigen::VectorXd(5);
  g.denominator << 1.0, d1[1] + d2[1], d1[2] + d2[2] + d1[1] * d2[1],
      d1[1] * d2[2] + d1[2] * d2[1], d1[2] * d2[2];
  g.numerator = Eigen::VectorXd::Constant(1, 3600.0 * 190.0 * 190.0);
  TfFitOptions o;
  o.numerator_order = 0;
  o.denominator_order = 4;
  TfFitResult r;
  std::string error;
  ASSERT_TRUE(FitTransferFunction(Sampled(g, 5.0, 300.0, 200, 0.01, 3), o, &r, &error))
      << error;
  ASSERT_EQ(r.modes.size(), 2u);
  EXPECT_NEAR(r.modes[0].natural_frequency_rad_s / 60.0, 1.0, 0.01);
  EXPECT_NEAR(r.modes[1].natural_frequency_rad_s / 190.0, 1.0, 0.01);
  EXPECT_NEAR(r.modes[0].damping_ratio / 0.05, 1.0, 0.1);
  EXPECT_NEAR(r.modes[1].damping_ratio / 0.03, 1.0, 0.1);
}

TEST(TfFit, TooFewPointsAreRefused) {
  TfFitOptions o;
  o.numerator_order = 2;
  o.denominator_order = 4;
  TfFitResult r;
  std::string error;
  EXPECT_FALSE(FitTransferFunction(Sampled(SecondOrder(40, 0.8, 1), 1, 100, 3, 0, 1), o,
                                   &r, &error));
  EXPECT_NE(error.find("3 points in the band"), std::string::npos) << error;
  o.numerator_order = 3;
  o.denominator_order = 2;
  EXPECT_FALSE(FitTransferFunction(Sampled(SecondOrder(40, 0.8, 1), 1, 100, 30, 0, 1), o,
                                   &r, &error));
  EXPECT_NE(error.find("proper"), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::ident
