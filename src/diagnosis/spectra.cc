#include "feeler/diagnosis/spectra.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <sstream>
#include <unsupported/Eigen/FFT>

#include "diagnosis/svg_plot.h"
#include "feeler/common/check.h"
#include "feeler/common/error.h"

namespace feeler::diagnosis {
namespace {

std::string Fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

bool IsPowerOfTwo(int n) { return n > 0 && (n & (n - 1)) == 0; }

}  // namespace

std::vector<size_t> ResidualRunStarts(const std::vector<ResidualRow>& rows,
                                      double rate_hz, bool split_at_gaps) {
  // A row more than kMaxStep sampling periods after the one before it starts
  // a new run: one missing row (2 periods) is a gap, the frames' jitter
  // (a few % of a period) is not.
  constexpr double kMaxStep = 1.5;
  const double max_step_s = split_at_gaps && rate_hz > 0
                                ? kMaxStep / rate_hz
                                : std::numeric_limits<double>::infinity();
  std::vector<size_t> starts;
  for (size_t i = 0; i < rows.size(); ++i)
    if (i == 0 || rows[i].t_s < rows[i - 1].t_s ||
        rows[i].t_s - rows[i - 1].t_s > max_step_s)
      starts.push_back(i);
  return starts;
}

namespace {

// The longest stretch of finite values inside one run.
size_t LongestRun(const std::vector<size_t>& starts, const std::vector<double>& z) {
  size_t longest = 0;
  for (size_t r = 0; r < starts.size(); ++r) {
    const size_t end = r + 1 < starts.size() ? starts[r + 1] : z.size();
    size_t len = 0;
    for (size_t i = starts[r]; i < end; ++i) {
      len = std::isfinite(z[i]) ? len + 1 : 0;
      longest = std::max(longest, len);
    }
  }
  return longest;
}

std::vector<double> Zs(const std::vector<ResidualRow>& rows) {
  std::vector<double> z(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) z[i] = rows[i].z;
  return z;
}

}  // namespace

double LogFrequencyPlot::X(double f_hz) const {
  return left + (width - left - right) * (std::log10(f_hz) - log_f0) /
                    std::max(1e-9, log_f1 - log_f0);
}

double LogFrequencyPlot::Y(double value) const {
  return top + (height - top - bottom) * (hi - value) / (hi - lo);
}

void LogFrequencyPlot::Open(std::ostringstream* h) const {
  *h << "<svg width=" << width << " height=" << height
     << " style=\"font-size:11px;font-family:sans-serif\"><rect x=" << left
     << " y=" << top << " width=" << width - left - right
     << " height=" << height - top - bottom << " fill=none stroke=#999 />";
  for (int d = static_cast<int>(std::floor(log_f0));
       d <= static_cast<int>(std::ceil(log_f1)); ++d)
    for (int m = 1; m < 10; ++m) {
      const double f = m * std::pow(10.0, d);
      if (std::log10(f) < log_f0 - 1e-12 || std::log10(f) > log_f1 + 1e-12) continue;
      *h << "<line x1=" << Fmt("%.1f", X(f)) << " x2=" << Fmt("%.1f", X(f))
         << " y1=" << top << " y2=" << height - bottom << " stroke=#eee />";
      if (m == 1 || m == 2 || m == 5)
        *h << "<text x=" << Fmt("%.1f", X(f)) << " y=" << height - bottom + 14
           << " text-anchor=middle>" << Fmt("%g", f) << "</text>";
    }
  *h << "<text x=" << width - right << " y=" << height - 2
     << " text-anchor=end>f (Hz)</text>";
}

bool SpectrumOptions::IsValid(std::string* error) const {
  if (min_segment_length < 16 || !IsPowerOfTwo(min_segment_length))
    return common::Fail(error,
                        "spectrum min_segment_length must be a power of two >= 16");
  if (max_segment_length < min_segment_length || !IsPowerOfTwo(max_segment_length))
    return common::Fail(error,
                        "spectrum max_segment_length must be a power of two >= "
                        "min_segment_length");
  return true;
}

bool WelchPsd(const std::vector<double>& z, const std::vector<size_t>& run_starts,
              int segment_length, double rate_hz, std::vector<double>* f_hz,
              std::vector<double>* psd, int* segments) {
  FEELER_CHECK(segment_length >= 2 && segment_length % 2 == 0)
      << "WelchPsd: segment_length must be even and >= 2";
  FEELER_CHECK(rate_hz > 0) << "WelchPsd: rate_hz must be > 0";
  f_hz->clear();
  psd->clear();
  *segments = 0;
  const size_t L = static_cast<size_t>(segment_length);
  const size_t hop = L / 2;
  std::vector<double> w(L);
  double w2 = 0.0;
  for (size_t k = 0; k < L; ++k) {
    w[k] = 0.5 - 0.5 * std::cos(2.0 * M_PI * k / L);  // periodic Hann
    w2 += w[k] * w[k];
  }
  std::vector<double> acc(L / 2 + 1, 0.0), buf(L);
  std::vector<std::complex<double>> spec;
  Eigen::FFT<double> fft;
  for (size_t r = 0; r < run_starts.size(); ++r) {
    const size_t run_begin = run_starts[r];
    const size_t run_end = r + 1 < run_starts.size() ? run_starts[r + 1] : z.size();
    FEELER_CHECK(run_begin <= run_end && run_end <= z.size())
        << "WelchPsd: run_starts out of order";
    // A non-finite value ends a stretch: segments lie within the finite
    // stretches of a run (a value skipped would join samples that are not
    // neighbours).
    size_t begin = run_begin;
    while (begin < run_end) {
      while (begin < run_end && !std::isfinite(z[begin])) ++begin;
      size_t end = begin;
      while (end < run_end && std::isfinite(z[end])) ++end;
      for (size_t s = begin; s + L <= end; s += hop) {
        for (size_t k = 0; k < L; ++k) buf[k] = w[k] * z[s + k];
        fft.fwd(spec, buf);
        for (size_t k = 0; k <= L / 2; ++k) acc[k] += std::norm(spec[k]);
        ++*segments;
      }
      begin = end;
    }
  }
  if (*segments == 0) return false;
  for (size_t k = 0; k <= L / 2; ++k) {
    f_hz->push_back(rate_hz * static_cast<double>(k) / static_cast<double>(L));
    psd->push_back(acc[k] / (w2 * *segments));
  }
  return true;
}

std::vector<ResidualSpectrum> ResidualSpectra(const ReplayResult& before,
                                              const ReplayResult& after,
                                              const SpectrumOptions& o, int max_levels) {
  std::string error;
  FEELER_CHECK(o.IsValid(&error)) << "ResidualSpectra: " << error;
  std::vector<ResidualSpectrum> out;
  for (int c = 0; c < kNumChannels; ++c) {
    const bool imu = c == kImuGyro || c == kImuAccel;
    const double fs =
        imu && before.imu_row_rate_hz > 0 ? before.imu_row_rate_hz : before.frame_rate_hz;
    const std::vector<ResidualRow>& rows = before.channels[c];
    if (!(fs > 0) || rows.empty()) continue;
    // The contact channel's rows are a sequence of points from many taps
    // (one band in the grid): its order is its time. Every other channel is
    // cut where rows are missing (contacts, settle windows, pose gaps).
    const bool gaps = !IsContactChannel(c);
    const std::vector<size_t> starts = ResidualRunStarts(rows, fs, gaps);
    const std::vector<double> z = Zs(rows);
    const size_t longest = LongestRun(starts, z);
    int L = o.min_segment_length;
    if (longest < static_cast<size_t>(L)) continue;
    while (2 * L <= o.max_segment_length && static_cast<size_t>(8 * L) <= longest) L *= 2;
    ResidualSpectrum s;
    s.channel = c;
    s.rate_hz = fs;
    s.segment_length = L;
    if (!WelchPsd(z, starts, L, fs, &s.f_hz, &s.psd_before, &s.segments_before)) continue;
    const std::vector<ResidualRow>& rows_after = after.channels[c];
    std::vector<double> f_after;
    if (!WelchPsd(Zs(rows_after), ResidualRunStarts(rows_after, fs, gaps), L, fs,
                  &f_after, &s.psd_after, &s.segments_after))
      s.psd_after.clear();
    // The gap grid's octaves (gap_grid.cc: as many levels as the rows allow).
    if (!IsContactChannel(c)) {
      const int levels = std::max(
          1,
          std::min(max_levels, static_cast<int>(std::floor(std::log2(rows.size()))) - 3));
      for (int k = 2; k <= levels + 1; ++k)
        s.band_edges_hz.push_back(fs / std::pow(2.0, k));
    }
    out.push_back(std::move(s));
  }
  return out;
}

std::string ResidualSpectraHtml(const std::vector<ResidualSpectrum>& spectra) {
  if (spectra.empty()) return std::string();
  std::ostringstream h;
  h << "<h2>Residual spectra</h2><p>Welch PSD of each channel's normalised residual z "
       "(rows in order at the channel's rate, Hann segments with 50 % overlap), in dB "
       "over the noise floor: a white residual at the configured noise has 0 dB "
       "(grey line). Black: the model; red: with the selected effects. Dotted: the gap "
       "grid's octave band edges.</p>\n";
  for (const ResidualSpectrum& s : spectra) {
    if (s.f_hz.size() < 3) continue;
    // Bins 1 … L/2 on a log axis (the DC bin has no place on it).
    const double f0 = s.f_hz[1], f1 = s.f_hz.back();
    auto db = [](double p) { return 10.0 * std::log10(std::max(p, 1e-3)); };
    double lo = -3.0, hi = 3.0;
    for (size_t k = 1; k < s.f_hz.size(); ++k) {
      lo = std::min(lo, db(s.psd_before[k]));
      hi = std::max(hi, db(s.psd_before[k]));
      if (k < s.psd_after.size()) {
        lo = std::min(lo, db(s.psd_after[k]));
        hi = std::max(hi, db(s.psd_after[k]));
      }
    }
    lo = std::floor(lo) - 1.0;
    hi = std::ceil(hi) + 1.0;
    LogFrequencyPlot plot;
    plot.height = 200;
    const double W = plot.width, H = plot.height, L = plot.left, R = plot.right,
                 T = plot.top, B = plot.bottom;
    plot.log_f0 = std::log10(f0);
    plot.log_f1 = std::log10(f1);
    plot.lo = lo;
    plot.hi = hi;
    auto X = [&](double f) { return plot.X(f); };
    auto Y = [&](double v) { return plot.Y(v); };
    h << "<h3>" << ChannelName(s.channel) << "</h3><p>" << Fmt("%.4g", s.rate_hz)
      << " rows/s, segments of " << s.segment_length << " rows: " << s.segments_before
      << " (model)";
    if (!s.psd_after.empty()) h << ", " << s.segments_after << " (selected)";
    h << "</p>\n";
    plot.Open(&h);
    for (double e : s.band_edges_hz)
      if (e > f0 && e < f1)
        h << "<line x1=" << Fmt("%.1f", X(e)) << " x2=" << Fmt("%.1f", X(e))
          << " y1=" << T << " y2=" << H - B << " stroke=#888 stroke-dasharray=\"2,3\" />";
    // Ticks on whole dB, 3 to 6 of them, 0 dB among them.
    double step = 1.0;
    for (double st : {1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0}) {
      step = st;
      if ((hi - lo) / st <= 6.0) break;
    }
    for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9; v += step)
      h << "<text x=" << L - 4 << " y=" << Fmt("%.1f", Y(v) + 4) << " text-anchor=end>"
        << Fmt("%g", v) << "</text>";
    h << "<line x1=" << L << " x2=" << W - R << " y1=" << Fmt("%.1f", Y(0.0))
      << " y2=" << Fmt("%.1f", Y(0.0)) << " stroke=#999 stroke-width=1.5 />";
    h << "<text x=12 y=" << (T + H - B) / 2 << " transform=\"rotate(-90 12 "
      << (T + H - B) / 2 << ")\" text-anchor=middle>PSD of z (dB)</text>";
    auto line = [&](const std::vector<double>& p, const char* style) {
      if (p.size() != s.f_hz.size()) return;
      h << "<polyline fill=none " << style << " points=\"";
      for (size_t k = 1; k < p.size(); ++k)
        h << Fmt("%.1f", X(s.f_hz[k])) << "," << Fmt("%.1f", Y(db(p[k]))) << " ";
      h << "\" />";
    };
    line(s.psd_before, "stroke=#000 stroke-width=1.3");
    line(s.psd_after, "stroke=#c33 stroke-width=1.1");
    h << "</svg>\n";
  }
  return h.str();
}

}  // namespace feeler::diagnosis
