// Where the gap lies (tracker issue 15, step 2): the normalised residuals of
// a replay (replay.h) on a grid channel × regime × band.
//
// Bands: a decimated Haar transform of each channel's residual sequence (rows
// in time order, taken as sampled at the mean frame rate): level k's detail
// coefficients hold the octave [f_s/2^(k+1), f_s/2^k]; the last level's
// approximation the band from 0 (a constant bias lands there). The transform
// is orthonormal, so under the model (white unit residuals) every coefficient
// is N(0, 1) and a cell's energy E over ν coefficients is χ²_ν. A coefficient
// belongs to the regimes of the row at its centre. The contact channel (rows
// only in contact, from many taps) has one band, "all".
//
// Coloured channels: the IMU rows' noise passes the smoothing operator
// (replay.h, ReplayResult::imu_row_acf), so a coefficient at level k has
// the expected energy e_k = Σ_ab ψ_a ψ_b ρ(a − b) (ψ the level's Haar
// wavelet, ρ the rows' autocorrelation under the model; Σ over the bands of
// e_k × coefficients is the rows' count, the operator's total gain). The
// operator also correlates a level's coefficients (HaarCoefficientAcf), so a
// cell of n coefficients is tested by Satterthwaite's match E ≈ g χ²_ν,
// ν = (tr C)² / tr C² = n² / (n + 2 Σ_m N_m r(m)²) (N_m: the cell's pairs m
// coefficients apart, r their correlation), g = n e_k / ν; its excess is
// E / (n e_k) − 1.
//
// A cell is significant when its channel's mean z² exceeds 1 + min_channel_excess,
// its ν is at least 4, and its E/g exceeds ν with p < alpha / (number of cells)
// (Wilson–Hilferty for χ²_ν, Bonferroni) and its excess E/(n e_k) − 1 is above
// min_excess (a practical floor: a model is not exact at 10⁻³ of the noise).
// Per channel: the Ljung–Box whiteness statistic over `lags` lags against
// the χ² 99 % quantile, and the correlation of the residual with each
// candidate regressor (99 %, two-sided; informative only: the residuals of a
// wrong model are not independent).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "feeler/diagnosis/replay.h"

namespace feeler::diagnosis {

struct GapOptions {
  int max_levels = 7;       ///< Octave bands below Nyquist (plus the lowest band).
  double alpha = 0.01;      ///< Family-wise level of the cell tests.
  double min_excess = 0.5;  ///< Excess energy ratio below which no cell is a gap.
  /// A channel whose mean z² is within 1 + this has no gap: its cells are
  /// located but not significant (a replay is not exact where the log's
  /// inputs are interpolated, the turnarounds between motor commands).
  double min_channel_excess = 0.1;
  int lags = 20;  ///< Ljung–Box lags.
  bool IsValid(std::string* error) const;
};

struct GapCell {
  int channel = 0;
  int regime = 0;  ///< Index of the Regime bit.
  int band = 0;    ///< 0: finest (Nyquist octave); -1: all frequencies.
  double band_low_hz = 0.0, band_high_hz = 0.0;
  int64_t dof = 0;        ///< Coefficients in the cell.
  double energy = 0.0;    ///< Σ of their squares.
  double expected = 1.0;  ///< Energy per coefficient under the model.
  double excess = 0.0;    ///< energy / (dof · expected) − 1 (0 under the model).
  /// Satterthwaite's effective degrees of freedom, (tr C)² / tr C² with C
  /// the coefficients' covariance under the model (= dof when white).
  double dof_effective = 0.0;
  double z = 0.0;  ///< Wilson–Hilferty normal score of χ²_dof_effective.
  bool significant = false;
};

struct ChannelStats {
  int channel = 0;
  int64_t rows = 0;
  double mean_z2 = 0.0;  ///< 1 under the model.
  double ljung_box_q = 0.0;
  double ljung_box_threshold = 0.0;  ///< χ²_lags 99 % quantile.
  bool white = true;
  std::array<double, kNumRegressors> correlation{};
  std::array<bool, kNumRegressors> correlated{};
};

struct GapGrid {
  std::vector<GapCell> cells;
  std::vector<ChannelStats> channels;
  double z_threshold = 0.0;  ///< Normal score a cell must pass.
  int significant_cells = 0;
};

/// Expected energy of one Haar coefficient at `level` (1: the finest detail)
/// of a unit-variance sequence with autocorrelation acf[lag] (0 beyond);
/// detail false: the level's approximation. 1 when acf has no lag 1.
double HaarExpectedEnergy(const std::vector<double>& acf, int level, bool detail);

/// The autocorrelation of the level's coefficients (lag m: coefficients m
/// apart, rows m 2^level apart) under the rows' acf: γ(m) / γ(0) with
/// γ(m) = Σ_ab ψ_a ψ_b ρ(a − b + m 2^level), lags 0 … while any term is
/// inside acf; {1} when acf has no lag 1. O(4^level + acf.size() 2^level).
std::vector<double> HaarCoefficientAcf(const std::vector<double>& acf, int level,
                                       bool detail);

GapGrid ComputeGapGrid(const ReplayResult& replay, const GapOptions& options);

/// Upper-tail normal quantile: Φ⁻¹(1 − p) for p in (0, 1).
double NormalUpperQuantile(double p);

}  // namespace feeler::diagnosis
