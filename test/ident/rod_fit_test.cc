#include "feeler/ident/rod_fit.h"

#include <gtest/gtest.h>

#include <cmath>

namespace feeler::ident {
namespace {

// H = c (Θ/θ − 1) with Θ/θ = ω_n²/(ω_n² − ω² + jωβ(ω)) and a damping that
// changes with frequency (as the describing function of quadratic drag does
// along a chirp): the fit must return ω_n, c and ζ_eq(ω) exactly (to solver
// tolerance, 1e-6 relative), whatever β(ω).
TEST(RodFit, RecoversOmegaAndStiffnessUnderFrequencyDependentDamping) {
  const double wn = 32.0, c = 0.55;
  FrequencyResponse frf;
  for (double w = 2.0; w < 150.0; w *= 1.02) {
    const double zeta = 0.05 + 0.4 * w / (w + 30.0);  // 0.05 → 0.38
    const std::complex<double> jw(0.0, w);
    const std::complex<double> ratio = wn * wn / (wn * wn - w * w + 2.0 * zeta * wn * jw);
    FrfPoint p;
    p.omega_rad_s = w;
    p.response = c * (ratio - 1.0);
    p.coherence = 1.0;
    frf.points.push_back(p);
  }
  RodFitResult r;
  std::string error;
  ASSERT_TRUE(FitRodNaturalFrequency(frf, RodFitOptions(), &r, &error)) << error;
  EXPECT_NEAR(r.omega_n_rad_s / wn, 1.0, 1e-6);
  EXPECT_NEAR(r.stiffness_Nm_rad / c, 1.0, 1e-6);
  ASSERT_EQ(r.damping.size(), frf.points.size());
  for (size_t i = 0; i < r.damping.size(); ++i) {
    const double w = r.omega_rad_s[i];
    EXPECT_NEAR(r.damping[i], 0.05 + 0.4 * w / (w + 30.0), 1e-5) << w;
  }
  EXPECT_LT(r.rms_residual, 1e-6);
}

TEST(RodFit, TooFewCoherentPointsIsAnError) {
  FrequencyResponse frf;
  for (int i = 1; i <= 5; ++i) {
    FrfPoint p;
    p.omega_rad_s = i;
    p.response = {0.1, 0.0};
    p.coherence = 0.2;  // below min_coherence 0.5
    frf.points.push_back(p);
  }
  RodFitResult r;
  std::string error;
  EXPECT_FALSE(FitRodNaturalFrequency(frf, RodFitOptions(), &r, &error));
  EXPECT_NE(error.find("0 points"), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::ident
