#include "feeler/ident/frf.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "feeler/ident/excitation.h"
#include "feeler/ident/transfer_function.h"

namespace feeler::ident {
namespace {

constexpr double kRateHz = 77.0;

// The motor G(s) of SYSTEM.md §5.
TransferFunction Motor() {
  TransferFunction g;
  g.numerator = Eigen::Vector2d(-8.13, 1597.0);
  g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
  return g;
}

// A lightly damped resonance like the rod in air: ω_n = 60 rad/s, ζ = 0.05,
// Γ/θ = −c (s² + 2ζω s)/(s² + 2ζω s + ω²), c = 0.552 N·m/rad.
TransferFunction Rod() {
  const double w = 60.0, z = 0.05, c = 0.552;
  TransferFunction g;
  g.numerator = Eigen::Vector3d(-c, -c * 2 * z * w, 0.0);
  g.denominator = Eigen::Vector3d(1.0, 2 * z * w, w * w);
  return g;
}

struct Record {
  std::vector<double> u, y;
};

// A log chirp 0.1–25 Hz over 150 s, then 3 s at rest, through `g`, sampled
// exactly at 77 Hz (the chirp is smooth and below Nyquist: no aliasing).
Record Simulate(const TransferFunction& g, double noise_sd, uint64_t seed) {
  ChirpOptions o;
  o.start_hz = 0.1;
  o.end_hz = 25.0;
  o.duration_s = 150.0;
  o.amplitude_rad = 0.1;
  auto chirp = Chirp::Create(o, nullptr);
  std::vector<double> t;
  for (size_t k = 0; k < static_cast<size_t>(153.0 * kRateHz); ++k)
    t.push_back(k / kRateHz);
  Record r;
  for (double tk : t) r.u.push_back(chirp->Value(tk));
  r.y = g.Simulate([&](double s) { return chirp->Value(s); }, t, 2e-4);
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> n(0.0, noise_sd);
  if (noise_sd > 0)
    for (double& v : r.y) v += n(gen);
  return r;
}

// The point nearest to ω.
const FrfPoint& Nearest(const FrequencyResponse& frf, double omega) {
  size_t best = 0;
  for (size_t i = 0; i < frf.points.size(); ++i)
    if (std::abs(frf.points[i].omega_rad_s - omega) <
        std::abs(frf.points[best].omega_rad_s - omega))
      best = i;
  return frf.points[best];
}

void ExpectMatches(const FrequencyResponse& frf, const TransferFunction& g, double omega,
                   double mag_rel_tol, double phase_tol) {
  const FrfPoint& p = Nearest(frf, omega);
  const std::complex<double> h = g.Evaluate(p.omega_rad_s);
  EXPECT_NEAR(p.magnitude / std::abs(h), 1.0, mag_rel_tol)
      << frf.method << " at " << p.omega_rad_s << " rad/s";
  // Unwrapped phase of a stable minimum-… system: compare modulo 2π.
  const double dphi = std::remainder(p.phase_rad - std::arg(h), 2 * M_PI);
  EXPECT_NEAR(dphi, 0.0, phase_tol) << frf.method << " at " << p.omega_rad_s << " rad/s";
}

TEST(Frf, WelchMatchesTheMotorResponse) {
  const auto rec = Simulate(Motor(), 0.0, 1);
  FrfOptions o;
  o.method = FrfOptions::Method::kWelch;
  o.segment_length = 512;
  FrequencyResponse frf;
  std::string error;
  ASSERT_TRUE(EstimateFrf(rec.u, rec.y, kRateHz, o, &frf, &error)) << error;
  // Band: ≤ 0.4 fs = 193.5 rad/s.
  EXPECT_LE(frf.points.back().omega_rad_s, 0.4 * 2 * M_PI * kRateHz);
  EXPECT_NEAR(frf.resolution_rad_s, 2 * M_PI * kRateHz / 512, 1e-12);
  // Noise-free: the errors are Hann leakage of a sweeping input (each segment
  // spans a few bins); measured < 0.5 %, bound at 2 % and 0.02 rad.
  for (double w : {3.0, 10.0, 40.0, 100.0, 150.0})
    ExpectMatches(frf, Motor(), w, 0.02, 0.02);
  for (const auto& p : frf.points)
    if (p.omega_rad_s > 2.0) EXPECT_GT(p.coherence, 0.99) << p.omega_rad_s;
}

TEST(Frf, FftRatioMatchesTheRodResonanceWithNoise) {
  // Noise 1 mN·m (the sensor's resolution, SYSTEM.md §3) on Γ.
  const auto rec = Simulate(Rod(), 1e-3, 2);
  FrfOptions o;
  o.method = FrfOptions::Method::kFft;
  o.input_energy_threshold = 1e-2;
  FrequencyResponse frf;
  std::string error;
  ASSERT_TRUE(EstimateFrf(rec.u, rec.y, kRateHz, o, &frf, &error)) << error;
  EXPECT_EQ(frf.method, "fft");
  EXPECT_TRUE(std::isnan(frf.points.front().coherence));
  // Single-record ratio: no averaging, so bin-to-bin scatter; bound at 5 % and
  // 0.05 rad around the resonance (|H| ≥ 0.3 N·m/rad there) and above it.
  for (double w : {30.0, 55.0, 60.0, 65.0, 100.0})
    ExpectMatches(frf, Rod(), w, 0.05, 0.05);
}

TEST(Frf, WelchRodPeakAndCoherence) {
  const auto rec = Simulate(Rod(), 1e-3, 3);
  FrfOptions o;
  o.segment_length = 1024;
  FrequencyResponse frf;
  std::string error;
  ASSERT_TRUE(EstimateFrf(rec.u, rec.y, kRateHz, o, &frf, &error)) << error;
  // Off the peak: 3 %, 0.05 rad. At the peak the windowed segments (13 s)
  // cut the ringing of the resonance (decay time 1/(ζω_n) = 0.33 s) and the
  // sweep crosses the half-power band in ~3 s: a bias of order
  // 1/(ζω_n T_seg) ≈ 3 %; measured 4.3 % at 60 rad/s, bound at 6 %.
  for (double w : {20.0, 120.0}) ExpectMatches(frf, Rod(), w, 0.03, 0.05);
  for (double w : {57.0, 60.0, 63.0}) ExpectMatches(frf, Rod(), w, 0.06, 0.05);
  EXPECT_GT(Nearest(frf, 60.0).coherence, 0.98);  // measured 0.988
}

TEST(Frf, BandIsLimitedToTheExcitation) {
  // A chirp from 2 to 5 Hz: points outside ≈ 12.6–31 rad/s carry no energy.
  ChirpOptions co;
  co.start_hz = 2.0;
  co.end_hz = 5.0;
  co.duration_s = 60.0;
  auto chirp = Chirp::Create(co, nullptr);
  std::vector<double> u, t;
  for (size_t k = 0; k < static_cast<size_t>(60 * kRateHz); ++k) {
    t.push_back(k / kRateHz);
    u.push_back(chirp->Value(t.back()));
  }
  const auto y = Motor().Simulate([&](double s) { return chirp->Value(s); }, t, 2e-4);
  FrfOptions o;
  o.input_energy_threshold = 1e-2;
  FrequencyResponse frf;
  std::string error;
  ASSERT_TRUE(EstimateFrf(u, y, kRateHz, o, &frf, &error)) << error;
  EXPECT_GT(frf.points.front().omega_rad_s, 2 * M_PI * 2.0 * 0.8);
  EXPECT_LT(frf.points.back().omega_rad_s, 2 * M_PI * 5.0 * 1.2);
}

TEST(Frf, ConstantInputIsRefused) {
  std::vector<double> u(2000, 0.3), y(2000);
  for (size_t k = 0; k < y.size(); ++k) y[k] = std::sin(0.1 * k);
  FrequencyResponse frf;
  std::string error;
  EXPECT_FALSE(EstimateFrf(u, y, kRateHz, FrfOptions(), &frf, &error));
  EXPECT_NE(error.find("constant"), std::string::npos) << error;
}

TEST(Frf, TooShortRecordIsRefused) {
  std::vector<double> u(300), y(300);
  for (size_t k = 0; k < u.size(); ++k) u[k] = y[k] = std::sin(0.3 * k);
  FrequencyResponse frf;
  std::string error;
  EXPECT_FALSE(EstimateFrf(u, y, kRateHz, FrfOptions(), &frf, &error));  // segment 512
  EXPECT_NE(error.find("shorter than one Welch segment"), std::string::npos) << error;
  std::vector<double> tiny(10, 1.0);
  EXPECT_FALSE(EstimateFrf(tiny, tiny, kRateHz, FrfOptions(), &frf, &error));
  EXPECT_NE(error.find("too short"), std::string::npos) << error;
  EXPECT_FALSE(EstimateFrf(u, tiny, kRateHz, FrfOptions(), &frf, &error));
}

TEST(Frf, UnwrapPhaseRemovesTwoPiJumps) {
  std::vector<double> p = {0.0, -2.0, -3.0, 3.0, 2.0, 0.5, -1.0, -2.5, 2.5};
  UnwrapPhase(&p);
  for (size_t k = 1; k < p.size(); ++k) EXPECT_LT(std::abs(p[k] - p[k - 1]), M_PI);
  EXPECT_NEAR(p[3], 3.0 - 2 * M_PI, 1e-12);
  EXPECT_NEAR(p[8], 2.5 - 4 * M_PI, 1e-12);
}

}  // namespace
}  // namespace feeler::ident
