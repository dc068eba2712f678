#include "feeler/diagnosis/gap_grid.h"

#include <algorithm>
#include <cmath>

#include "feeler/common/error.h"

namespace feeler::diagnosis {
namespace {

double WilsonHilfertyZ(double energy, double dof) {
  const double v = 2.0 / (9.0 * dof);
  return (std::cbrt(energy / dof) - (1.0 - v)) / std::sqrt(v);
}

double ChiSquareQuantile(double dof, double z) {
  const double v = 2.0 / (9.0 * dof);
  const double c = 1.0 - v + z * std::sqrt(v);
  return dof * c * c * c;
}

int RegimeIndex(uint8_t bits, bool rov) {
  for (int r = 0; r < kNumExclusiveRegimes; ++r) {
    const bool is_rov = r >= 4;
    if (is_rov == rov && (bits & (1 << r))) return r;
  }
  return -1;
}

}  // namespace

namespace {

// The level's Haar wavelet (detail) or scaling function (approximation), of
// length 2^level, unit norm.
std::vector<double> HaarFilter(int level, bool detail) {
  const size_t len = size_t{1} << level;
  std::vector<double> wv(len, std::pow(2.0, -0.5 * level));
  if (detail)
    for (size_t a = len / 2; a < len; ++a) wv[a] = -wv[a];
  return wv;
}

}  // namespace

double HaarExpectedEnergy(const std::vector<double>& acf, int level, bool detail) {
  if (acf.size() < 2 || level < 1) return 1.0;
  const std::vector<double> wv = HaarFilter(level, detail);
  const size_t len = wv.size();
  double e = 0.0;
  for (size_t a = 0; a < len; ++a)
    for (size_t b = 0; b < len; ++b) {
      const size_t d = a > b ? a - b : b - a;
      if (d < acf.size()) e += wv[a] * wv[b] * acf[d];
    }
  return e;
}

std::vector<double> HaarCoefficientAcf(const std::vector<double>& acf, int level,
                                       bool detail) {
  if (acf.size() < 2 || level < 1) return {1.0};
  const std::vector<double> wv = HaarFilter(level, detail);
  const auto len = static_cast<int64_t>(wv.size());
  const auto nacf = static_cast<int64_t>(acf.size());
  // W(d) = Σ_{a − b = d} ψ_a ψ_b, d in (−len, len): O(4^level) once.
  std::vector<double> wd(2 * len - 1, 0.0);
  for (int64_t a = 0; a < len; ++a)
    for (int64_t b = 0; b < len; ++b) wd[a - b + len - 1] += wv[a] * wv[b];
  // γ(m) = Σ_d W(d) ρ(d + m 2^level); ρ(s) = 0 for |s| ≥ acf.size().
  std::vector<double> gamma;
  for (int64_t m = 0;; ++m) {
    const int64_t shift = m * len;
    if (shift - (len - 1) >= nacf) break;
    double g = 0.0;
    for (int64_t d = -(len - 1); d <= len - 1; ++d) {
      const int64_t s = std::llabs(d + shift);
      if (s < nacf) g += wd[d + len - 1] * acf[s];
    }
    gamma.push_back(g);
  }
  const double g0 = gamma[0];
  if (!(g0 > 0)) return {1.0};
  for (double& g : gamma) g /= g0;
  return gamma;
}

bool GapOptions::IsValid(std::string* error) const {
  if (max_levels < 1 || max_levels > 20)
    return common::Fail(error, "gap max_levels must be in [1, 20]");
  if (!(alpha > 0 && alpha < 1))
    return common::Fail(error, "gap alpha must be in (0, 1)");
  if (!(min_excess >= 0)) return common::Fail(error, "gap min_excess must be >= 0");
  if (!(min_channel_excess >= 0))
    return common::Fail(error, "gap min_channel_excess must be >= 0");
  if (lags < 1) return common::Fail(error, "gap lags must be >= 1");
  return true;
}

double NormalUpperQuantile(double p) {
  double lo = -40.0, hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (0.5 * std::erfc(mid / std::sqrt(2.0)) > p)
      lo = mid;
    else
      hi = mid;
  }
  return 0.5 * (lo + hi);
}

GapGrid ComputeGapGrid(const ReplayResult& replay, const GapOptions& o) {
  GapGrid g;
  const double z99 = NormalUpperQuantile(0.01);
  for (int c = 0; c < kNumChannels; ++c) {
    // The IMU channels' rows come at their own rate.
    const bool imu = c == kImuGyro || c == kImuAccel;
    const double fs =
        imu && replay.imu_row_rate_hz > 0 ? replay.imu_row_rate_hz : replay.frame_rate_hz;
    const std::vector<ResidualRow>& rows = replay.channels[c];
    const size_t n = rows.size();
    ChannelStats st;
    st.channel = c;
    st.rows = static_cast<int64_t>(n);
    if (n < 16) {
      g.channels.push_back(st);
      continue;
    }
    // Whiteness and regressors.
    double sum2 = 0.0, mean = 0.0;
    for (const ResidualRow& r : rows) {
      sum2 += r.z * r.z;
      mean += r.z;
    }
    mean /= n;
    st.mean_z2 = sum2 / n;
    double var = 0.0;
    for (const ResidualRow& r : rows) var += (r.z - mean) * (r.z - mean);
    const int lags = std::min<int>(o.lags, static_cast<int>(n / 4));
    double q = 0.0;
    for (int k = 1; k <= lags; ++k) {
      double acc = 0.0;
      for (size_t i = k; i < n; ++i) acc += (rows[i].z - mean) * (rows[i - k].z - mean);
      const double rho = var > 0 ? acc / var : 0.0;
      q += rho * rho / (n - k);
    }
    st.ljung_box_q = n * (n + 2.0) * q;
    st.ljung_box_threshold = ChiSquareQuantile(lags, z99);
    st.white = st.ljung_box_q <= st.ljung_box_threshold;
    const double t_crit = NormalUpperQuantile(0.005);
    for (int j = 0; j < kNumRegressors; ++j) {
      double mx = 0.0;
      for (const ResidualRow& r : rows) mx += r.x[j];
      mx /= n;
      double sxy = 0.0, sxx = 0.0;
      for (const ResidualRow& r : rows) {
        sxy += (r.x[j] - mx) * (r.z - mean);
        sxx += (r.x[j] - mx) * (r.x[j] - mx);
      }
      const double rr = (sxx > 0 && var > 0) ? sxy / std::sqrt(sxx * var) : 0.0;
      st.correlation[j] = rr;
      const double t = rr * std::sqrt((n - 2.0) / std::max(1e-12, 1.0 - rr * rr));
      st.correlated[j] = std::abs(t) > t_crit;
    }
    g.channels.push_back(st);

    // Cells.
    // Energy per coefficient under the model: 1 for white rows; the IMU
    // rows' noise is coloured by the smoothing operator (replay.h).
    const std::vector<double> no_acf;
    const std::vector<double>& acf =
        c == kImuGyro ? replay.imu_row_acf[0]
                      : (c == kImuAccel ? replay.imu_row_acf[1] : no_acf);
    double expected = 1.0;
    // The coefficients' correlation within the level (lag 0 … M; {1}: white).
    std::vector<double> coef_acf{1.0};
    auto add = [&](int regime, int band, double lo, double hi,
                   const std::vector<std::pair<double, int>>& coef, double pair_sum) {
      GapCell cell;
      cell.channel = c;
      cell.regime = regime;
      cell.band = band;
      cell.band_low_hz = lo;
      cell.band_high_hz = hi;
      for (const auto& [v, r] : coef) {
        (void)r;
        cell.energy += v * v;
        ++cell.dof;
      }
      if (cell.dof == 0) return;
      cell.expected = expected;
      cell.excess = cell.energy / (cell.dof * expected) - 1.0;
      // Satterthwaite: E ≈ g χ²_ν with ν = (tr C)² / tr C², g = n e / ν.
      const auto nd = static_cast<double>(cell.dof);
      cell.dof_effective = nd * nd / (nd + 2.0 * pair_sum);
      cell.z = WilsonHilfertyZ(cell.energy / (nd * expected) * cell.dof_effective,
                               cell.dof_effective);
      g.cells.push_back(cell);
    };
    auto split = [&](const std::vector<double>& coef, const std::vector<size_t>& centre,
                     int band, double lo, double hi) {
      std::vector<uint8_t> in(coef.size());
      for (int reg = 0; reg < kNumRegimes; ++reg) {
        std::vector<std::pair<double, int>> sel;
        for (size_t j = 0; j < coef.size(); ++j) {
          const uint8_t bits = rows[centre[j]].regimes;
          in[j] = reg < kNumExclusiveRegimes ? RegimeIndex(bits, reg >= 4) == reg
                                             : (bits & (1 << reg)) != 0;
          if (in[j]) sel.emplace_back(coef[j], reg);
        }
        // Σ_{m ≥ 1} (pairs of the cell's coefficients m apart) r(m)²:
        // tr C² / e² = n + 2 × this.
        double pair_sum = 0.0;
        for (size_t m = 1; m < coef_acf.size(); ++m) {
          int64_t pairs = 0;
          for (size_t j = 0; j + m < coef.size(); ++j) pairs += in[j] && in[j + m];
          pair_sum += static_cast<double>(pairs) * coef_acf[m] * coef_acf[m];
        }
        add(reg, band, lo, hi, sel, pair_sum);
      }
    };
    if (IsContactChannel(c)) {
      std::vector<double> coef(n);
      std::vector<size_t> centre(n);
      for (size_t i = 0; i < n; ++i) {
        coef[i] = rows[i].z;
        centre[i] = i;
      }
      split(coef, centre, -1, 0.0, 0.5 * fs);
      continue;
    }
    const int levels = std::max(
        1, std::min(o.max_levels, static_cast<int>(std::floor(std::log2(n))) - 3));
    std::vector<double> a(n);
    std::vector<size_t> start(n), width(n, 1);
    for (size_t i = 0; i < n; ++i) {
      a[i] = rows[i].z;
      start[i] = i;
    }
    const double s2 = 1.0 / std::sqrt(2.0);
    for (int k = 1; k <= levels; ++k) {
      const size_t m = a.size() / 2;
      std::vector<double> next(m), det(m);
      std::vector<size_t> nstart(m), nwidth(m), centre(m);
      for (size_t j = 0; j < m; ++j) {
        next[j] = (a[2 * j] + a[2 * j + 1]) * s2;
        det[j] = (a[2 * j] - a[2 * j + 1]) * s2;
        nstart[j] = start[2 * j];
        nwidth[j] = width[2 * j] * 2;
        centre[j] = std::min(n - 1, nstart[j] + nwidth[j] / 2);
      }
      expected = HaarExpectedEnergy(acf, k, true);
      coef_acf = HaarCoefficientAcf(acf, k, true);
      split(det, centre, k - 1, fs / std::pow(2.0, k + 1), fs / std::pow(2.0, k));
      a.swap(next);
      start.swap(nstart);
      width.swap(nwidth);
      if (k == levels) {
        std::vector<size_t> ac(a.size());
        for (size_t j = 0; j < a.size(); ++j)
          ac[j] = std::min(n - 1, start[j] + width[j] / 2);
        expected = HaarExpectedEnergy(acf, k, false);
        coef_acf = HaarCoefficientAcf(acf, k, false);
        split(a, ac, k, 0.0, fs / std::pow(2.0, k + 1));
      }
    }
  }
  g.z_threshold = NormalUpperQuantile(o.alpha / std::max<size_t>(1, g.cells.size()));
  for (GapCell& cell : g.cells) {
    const bool channel_gap =
        g.channels[cell.channel].mean_z2 > 1.0 + o.min_channel_excess;
    cell.significant = channel_gap && cell.dof_effective >= 4 && cell.z > g.z_threshold &&
                       cell.excess > o.min_excess;
    if (cell.significant) ++g.significant_cells;
  }
  return g;
}

}  // namespace feeler::diagnosis
