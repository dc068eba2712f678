// Residual spectra of `feeler diagnose` (tracker issue 15, report.html): the
// Welch PSD of a normalised residual, in units where the noise floor (a white
// residual of unit variance) is 1.
#include "feeler/diagnosis/spectra.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/pipeline/diagnose_log.h"

namespace feeler::diagnosis {
namespace {

std::vector<double> WhiteNoise(size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> z(n);
  for (double& v : z) v = normal(rng);
  return z;
}

size_t PeakBin(const std::vector<double>& psd) {
  return std::max_element(psd.begin() + 1, psd.end()) - psd.begin();
}

// 16384 samples in segments of 256 with 50 % overlap: 127 segments. A bin's
// estimate is then ≈ χ² with 2 · 0.9 · 127 ≈ 230 degrees of freedom over
// its mean, relative σ ≈ 0.093 (0 and Nyquist, real bins: ≈ 0.13).
constexpr size_t kSamples = 16384;
constexpr int kSegment = 256;

TEST(WelchPsd, WhiteUnitResidualIsFlatAtTheNoiseFloor) {
  const std::vector<double> z = WhiteNoise(kSamples, 1);
  std::vector<double> f, psd;
  int segments = 0;
  ASSERT_TRUE(WelchPsd(z, {0}, kSegment, 77.0, &f, &psd, &segments));
  EXPECT_EQ(segments, 127);
  ASSERT_EQ(psd.size(), static_cast<size_t>(kSegment / 2 + 1));
  EXPECT_DOUBLE_EQ(f.back(), 38.5);  // Nyquist at the given rate
  EXPECT_NEAR(f[1], 77.0 / kSegment, 1e-12);
  // Each inner bin within ±0.4 of 1 (4.3 σ; the largest of 127 bins is
  // expected near 3 σ), and their mean within ±0.04 (the Hann window
  // correlates neighbouring bins: ≈ 64 independent ones, σ ≈ 0.012, so
  // ≈ 3.5 σ; a PSD normalised by Σw instead of Σw² would be off by 33 %).
  double mean = 0.0;
  for (size_t k = 1; k + 1 < psd.size(); ++k) {
    EXPECT_NEAR(psd[k], 1.0, 0.4) << "bin " << k;
    mean += psd[k];
  }
  mean /= psd.size() - 2;
  EXPECT_NEAR(mean, 1.0, 0.04);
}

TEST(WelchPsd, ScalesWithTheResidualsVariance) {
  std::vector<double> z = WhiteNoise(kSamples, 2);
  for (double& v : z) v *= 2.0;  // a residual at twice the configured noise
  std::vector<double> f, psd;
  int segments = 0;
  ASSERT_TRUE(WelchPsd(z, {0}, kSegment, 100.0, &f, &psd, &segments));
  double mean = 0.0;
  for (size_t k = 1; k + 1 < psd.size(); ++k) mean += psd[k];
  mean /= psd.size() - 2;
  EXPECT_NEAR(mean, 4.0, 0.16);  // 4 × the white case's ±0.04
}

TEST(WelchPsd, SinusoidPeaksInItsBinWithItsPower) {
  // A sinusoid of amplitude A at bin 37 (and off the bin grid, at 52.4) on
  // top of the white residual.
  constexpr double kRate = 100.0, kA = 0.5;
  for (double bin : {37.0, 52.4}) {
    std::vector<double> z = WhiteNoise(kSamples, 3);
    const double f0 = bin * kRate / kSegment;
    for (size_t i = 0; i < z.size(); ++i)
      z[i] += kA * std::sin(2.0 * M_PI * f0 * i / kRate);
    std::vector<double> f, psd;
    int segments = 0;
    ASSERT_TRUE(WelchPsd(z, {0}, kSegment, kRate, &f, &psd, &segments));
    const size_t peak = PeakBin(psd);
    EXPECT_EQ(peak, static_cast<size_t>(std::lround(bin))) << "f0 " << f0;
    EXPECT_NEAR(f[peak], f0, 0.5 * kRate / kSegment);
    if (bin == 37.0) {
      // On its bin the Hann window gives (A Σw / 2)² / Σw² = A² L / 6 over the
      // floor's 1: 11.7. Tolerance 15 %: the sinusoid × noise cross term
      // has σ ≈ √(2 · 10.7) / √127 ≈ 0.41 (3.5 %), the noise bin 0.09.
      EXPECT_NEAR(psd[peak], kA * kA * kSegment / 6.0 + 1.0,
                  0.15 * (kA * kA * kSegment / 6.0 + 1.0));
    }
    // Away from the peak (±4 bins: the Hann window's leakage is < 1e-3 of
    // the peak there) the floor is untouched: within ±0.4 of 1 as above.
    for (size_t k = 1; k + 1 < psd.size(); ++k)
      if (std::abs(static_cast<double>(k) - bin) > 4) EXPECT_NEAR(psd[k], 1.0, 0.4) << k;
  }
}

TEST(WelchPsd, SegmentsStayInsideTheirRuns) {
  // Three runs of 300 samples (the IMU channels' axes) with L = 64 and hop
  // 32: 8 segments per run (one run of 900 would give 27).
  const std::vector<double> z = WhiteNoise(900, 4);
  std::vector<double> f, psd;
  int segments = 0;
  ASSERT_TRUE(WelchPsd(z, {0, 300, 600}, 64, 10.0, &f, &psd, &segments));
  EXPECT_EQ(segments, 3 * 8);
  // A run shorter than a segment gives none.
  EXPECT_FALSE(WelchPsd(z, {0}, 1024, 10.0, &f, &psd, &segments));
}

TEST(WelchPsd, NonFiniteSamplesAreSkippedNotTheChannel) {
  // One NaN at 305 (in the second run) splits that run into stretches of 5
  // and 294 samples: the first holds no segment of 64, the second 8
  // (294 − 64 = 230 ≥ 7 hops of 32), so 8 + 8 + 8 segments as without it,
  // and none of them holds the NaN (the estimate stays finite, the noise
  // floor within the white-noise test's 1 ± 0.4 per bin over 24 segments:
  // relative σ per bin ≈ 1/√(0.9 · 24) ≈ 0.22, mean over 31 inner bins
  // within 1 ± 0.15).
  std::vector<double> z = WhiteNoise(900, 4);
  z[305] = NAN;
  z[700] = INFINITY;  // the third run: 100 + 199 samples, 2 + 5 segments
  std::vector<double> f, psd;
  int segments = 0;
  ASSERT_TRUE(WelchPsd(z, {0, 300, 600}, 64, 10.0, &f, &psd, &segments));
  EXPECT_EQ(segments, 8 + 8 + (2 + 5));
  double mean = 0.0;
  for (size_t k = 1; k + 1 < psd.size(); ++k) {
    ASSERT_TRUE(std::isfinite(psd[k])) << k;
    mean += psd[k];
  }
  EXPECT_NEAR(mean / (psd.size() - 2), 1.0, 0.15);
  // Only non-finite values: no segment.
  std::vector<double> bad(200, NAN);
  EXPECT_FALSE(WelchPsd(bad, {0}, 64, 10.0, &f, &psd, &segments));
}

TEST(ResidualRunStarts, RunsSplitWhereTimeGoesBackOrRowsAreMissing) {
  // 77 Hz rows: 0–99, then a contact leaves out 40 rows, then 100 more; an
  // axis restart (t back to 0) after them; one missing row (2 periods)
  // splits, the frames' jitter (±20 % of a period) does not.
  const double rate = 77.0;
  std::vector<ResidualRow> rows;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> jitter(-0.2, 0.2);
  auto add = [&](double k) {
    ResidualRow r;
    r.t_s = (k + jitter(rng)) / rate;
    rows.push_back(r);
  };
  for (int k = 0; k < 100; ++k) add(k);
  for (int k = 140; k < 240; ++k) add(k);
  for (int k = 0; k < 50; ++k) add(k);
  for (int k = 51; k < 80; ++k) add(k);  // row 50 missing
  const std::vector<size_t> starts = ResidualRunStarts(rows, rate, true);
  EXPECT_EQ(starts, (std::vector<size_t>{0, 100, 200, 250}));
  // Without the gaps (the contact channel: its points' order is its time),
  // only where t goes back.
  EXPECT_EQ(ResidualRunStarts(rows, rate, false), (std::vector<size_t>{0, 200}));
}

// A replay's channel rows from a sequence of z (t at `rate`, `runs` runs).
std::vector<ResidualRow> Rows(const std::vector<double>& z, double rate, int runs) {
  std::vector<ResidualRow> rows(z.size());
  const size_t per_run = z.size() / runs;
  for (size_t i = 0; i < z.size(); ++i) {
    rows[i].t_s = static_cast<double>(i % per_run) / rate;
    rows[i].z = z[i];
  }
  return rows;
}

TEST(ResidualSpectra, ModelSinusoidGoesAndTheFloorStaysWithTheSelectedEffects) {
  ReplayResult before, after;
  before.frame_rate_hz = after.frame_rate_hz = 77.0;
  before.imu_row_rate_hz = after.imu_row_rate_hz = 10.0;
  // Moment: the model leaves a 6 Hz oscillation (a resonance off) that the
  // selected effect removes; IMU gyro: white in both, three axes of 200 rows.
  std::vector<double> moment = WhiteNoise(4096, 5);
  for (size_t i = 0; i < moment.size(); ++i)
    moment[i] += 1.5 * std::sin(2.0 * M_PI * 6.0 * i / 77.0);
  before.channels[kMoment] = Rows(moment, 77.0, 1);
  after.channels[kMoment] = Rows(WhiteNoise(4000, 6), 77.0, 1);
  before.channels[kImuGyro] = Rows(WhiteNoise(600, 7), 10.0, 3);
  after.channels[kImuGyro] = before.channels[kImuGyro];
  before.channels[kMotor] = Rows(WhiteNoise(10, 8), 77.0, 1);  // too few rows
  const std::vector<ResidualSpectrum> s =
      ResidualSpectra(before, after, SpectrumOptions(), 7);
  ASSERT_EQ(s.size(), 2u);
  const ResidualSpectrum& m = s[0];
  const ResidualSpectrum& g = s[1];
  EXPECT_EQ(m.channel, kMoment);
  EXPECT_EQ(g.channel, kImuGyro);
  // Moment: 4096 rows, segments of 256 (the cap), bins 0.30 Hz apart.
  EXPECT_EQ(m.segment_length, 256);
  EXPECT_DOUBLE_EQ(m.rate_hz, 77.0);
  const size_t peak = PeakBin(m.psd_before);
  EXPECT_NEAR(m.f_hz[peak], 6.0, 0.5 * 77.0 / 256);
  // 1.5² · 256 / 6 ≈ 96 on the bin (less off it, the sinusoid sits 0.05
  // bins away): at least 50 times the floor.
  EXPECT_GT(m.psd_before[peak], 50.0);
  ASSERT_EQ(m.psd_after.size(), m.psd_before.size());
  EXPECT_NEAR(m.psd_after[peak], 1.0, 0.6);  // 30 segments: bin σ ≈ 0.19, 3 σ
  // The gap grid's octave edges: f_s/4, f_s/8, … (7 levels at 4096 rows).
  ASSERT_EQ(m.band_edges_hz.size(), 7u);
  EXPECT_DOUBLE_EQ(m.band_edges_hz[0], 77.0 / 4);
  EXPECT_DOUBLE_EQ(m.band_edges_hz[6], 77.0 / 256);
  // Gyro: runs of 200 rows at 10 Hz: segments of 32 (≤ 200 / 4), 11 a run.
  EXPECT_EQ(g.segment_length, 32);
  EXPECT_EQ(g.segments_before, 33);
  EXPECT_DOUBLE_EQ(g.f_hz.back(), 5.0);
  double mean = 0.0;
  for (size_t k = 1; k + 1 < g.psd_before.size(); ++k) mean += g.psd_before[k];
  mean /= g.psd_before.size() - 2;
  // 33 segments × 15 inner bins, neighbours correlated: ≈ 250 independent
  // χ²₂ halves, σ of the mean ≈ 0.06; 0.25 is 4 σ.
  EXPECT_NEAR(mean, 1.0, 0.25);
  const std::string html = ResidualSpectraHtml(s);
  EXPECT_NE(html.find("<h3>moment_free</h3>"), std::string::npos);
  EXPECT_NE(html.find("<svg"), std::string::npos);
  EXPECT_TRUE(ResidualSpectraHtml({}).empty());
}

TEST(ResidualSpectra, BenchChirpStiffnessShowsAtTheResonanceAndGoesWithTheFit) {
  testing::ScenarioRun run =
      testing::RunScenario("bench_air_chirp", {"duration_s=20", "seed=1",
                                               "effects.stiffness_scale.enabled=true",
                                               "effects.stiffness_scale.value=1.15"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir out("spectra");
  pipeline::DiagnoseLogOptions o;
  o.log = run.dir;
  o.output_dir = out.str();
  o.config = run.system;
  o.config.medium = run.scenario.medium;
  o.diagnose.folds = 4;
  o.diagnose.coarse_points = 9;
  o.diagnose.fine_points = 5;
  o.diagnose.effects = {"stiffness_scale"};
  pipeline::DiagnoseLogSummary s;
  ASSERT_TRUE(pipeline::DiagnoseLog(o, &s)) << s.error;
  ASSERT_FALSE(s.result.selected.empty());
  const ResidualSpectrum* m = nullptr;
  for (const ResidualSpectrum& r : s.result.spectra)
    if (r.channel == kMoment) m = &r;
  ASSERT_NE(m, nullptr);
  ASSERT_EQ(m->psd_after.size(), m->psd_before.size());
  const size_t peak = PeakBin(m->psd_before);
  // A 15 % stiffer rod moves the resonance from 5.8 to 6.2 Hz: the model's
  // residual is largest between the two (within 1 Hz: 3 bins of 0.3 Hz) and
  // the fitted stiffness takes it down to under a hundredth there.
  // Measured (seed 1): the peak at 6.00 Hz, PSD 3332 before, 7.7 after.
  EXPECT_NEAR(m->f_hz[peak], 6.0, 1.0);
  EXPECT_LT(m->psd_after[peak], 0.01 * m->psd_before[peak]);
  std::ifstream html(out.str() + "/report.html");
  std::stringstream text;
  text << html.rdbuf();
  EXPECT_NE(text.str().find("Residual spectra"), std::string::npos);
  EXPECT_NE(text.str().find("<h3>moment_free</h3>"), std::string::npos);
}

}  // namespace
}  // namespace feeler::diagnosis
