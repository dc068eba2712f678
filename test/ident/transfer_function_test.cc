#include "feeler/ident/transfer_function.h"

#include <gtest/gtest.h>

#include <cmath>

namespace feeler::ident {
namespace {

TEST(IdentTransferFunction, MotorPolesZerosAndModes) {
  TransferFunction g;
  g.numerator = Eigen::Vector2d(-8.13, 1597.0);
  g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
  std::string error;
  ASSERT_TRUE(g.IsValid(&error)) << error;
  const auto poles = g.Poles();
  ASSERT_EQ(poles.size(), 2u);
  EXPECT_NEAR(poles[0].real(), -34.055, 1e-9);
  EXPECT_NEAR(std::abs(poles[0].imag()), std::sqrt(1597.0 - 34.055 * 34.055), 1e-9);
  const auto zeros = g.Zeros();
  ASSERT_EQ(zeros.size(), 1u);
  EXPECT_NEAR(zeros[0].real(), 1597.0 / 8.13, 1e-9);  // non-minimum phase
  const auto modes = g.Modes();
  ASSERT_EQ(modes.size(), 1u);
  EXPECT_NEAR(modes[0].natural_frequency_rad_s, std::sqrt(1597.0), 1e-9);
  EXPECT_NEAR(modes[0].damping_ratio, 68.11 / (2 * std::sqrt(1597.0)), 1e-12);
  EXPECT_DOUBLE_EQ(g.DcGain(), 1.0);
  const auto h = g.Evaluate(std::sqrt(1597.0));  // at ω_n: −j/(2ζ) + zero term
  EXPECT_NEAR(h.real(), -8.13 / 68.11, 1e-12);
  EXPECT_NEAR(h.imag(), -1597.0 / (68.11 * std::sqrt(1597.0)), 1e-12);
}

TEST(IdentTransferFunction, SimulatesAFirstOrderStepExactly) {
  TransferFunction g;  // 5/(s + 2)
  g.numerator = Eigen::VectorXd::Constant(1, 5.0);
  g.denominator = Eigen::Vector2d(1.0, 2.0);
  std::vector<double> t;
  for (int k = 0; k <= 300; ++k) t.push_back(0.01 * k);
  const auto y = g.Simulate([](double) { return 1.0; }, t, 1e-3);
  ASSERT_EQ(y.size(), t.size());
  // RK4 with h = 1e-3: global error ~ h⁴ ≈ 1e-12.
  for (size_t k = 0; k < t.size(); ++k)
    EXPECT_NEAR(y[k], 2.5 * (1 - std::exp(-2 * t[k])), 1e-9);
}

TEST(IdentTransferFunction, HeldInputIsIntegratedExactly) {
  TransferFunction g;  // 2/(s + 2): after a step to u at t0, y = u(1 − e^{−2(t−t0)})
  g.numerator = Eigen::VectorXd::Constant(1, 2.0);
  g.denominator = Eigen::Vector2d(1.0, 2.0);
  const std::vector<double> t = {0.0, 0.5, 0.50001, 1.5};
  const std::vector<double> u = {1.0, -1.0, -1.0, 0.0};  // switches at 0.5 s
  const auto y = g.SimulateHeld(t, u, 1e-3);
  ASSERT_EQ(y.size(), 4u);
  const double y05 = 1 - std::exp(-1.0);
  EXPECT_NEAR(y[1], y05, 1e-10);
  EXPECT_NEAR(y[3], -1 + (y05 + 1) * std::exp(-2.0), 1e-10);
  EXPECT_TRUE(g.SimulateHeld(t, {1.0}, 1e-3).empty());
}

TEST(IdentTransferFunction, BiproperModelHasFeedthrough) {
  TransferFunction g;  // (2s + 1)/(s + 1) = 2 − 1/(s + 1)
  g.numerator = Eigen::Vector2d(2.0, 1.0);
  g.denominator = Eigen::Vector2d(1.0, 1.0);
  const auto y = g.Simulate([](double) { return 1.0; }, {0.0, 1.0}, 1e-3);
  EXPECT_NEAR(y[0], 2.0, 1e-12);
  EXPECT_NEAR(y[1], 2.0 - (1 - std::exp(-1.0)), 1e-9);
  TransferFunction bad = g;
  bad.numerator = Eigen::Vector3d(1, 0, 0);
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_NE(error.find("improper"), std::string::npos);
  EXPECT_TRUE(bad.Simulate([](double) { return 1.0; }, {0.0}).empty());
}

TEST(IdentTransferFunction, PolynomialFromRootsInvertsRoots) {
  const std::vector<std::complex<double>> r = {{-1.0, 2.0}, {-1.0, -2.0}, {-3.0, 0.0}};
  const Eigen::VectorXd c = PolynomialFromRoots(r);  // (s² + 2s + 5)(s + 3)
  ASSERT_EQ(c.size(), 4);
  EXPECT_NEAR(c[0], 1, 1e-12);
  EXPECT_NEAR(c[1], 5, 1e-12);
  EXPECT_NEAR(c[2], 11, 1e-12);
  EXPECT_NEAR(c[3], 15, 1e-12);
}

}  // namespace
}  // namespace feeler::ident
