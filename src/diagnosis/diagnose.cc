#include "feeler/diagnosis/diagnose.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "feeler/common/check.h"
#include "feeler/common/error.h"
#include "feeler/io/log_directory.h"
#include "feeler/model/modal.h"

namespace feeler::diagnosis {
namespace {

double* Parameter(EffectValues* v, const std::string& effect, int component = 0) {
  if (effect == "encoder_offset") return &v->encoder_offset_ticks;
  if (effect == "time_offset") return &v->time_offset_s;
  if (effect == "stiffness_scale") return &v->stiffness_scale;
  if (effect == "ft_bias_drift") return &v->ft_bias_drift_N_m_s;
  if (effect == "quadratic_drag") return &v->drag_scale;
  if (effect == "added_mass") return &v->added_mass_scale;
  if (effect == "motor_backlash") return &v->backlash_rad;
  if (effect == "tip_sphere_radius") return &v->tip_radius_m;
  if (effect == "mocap_lever_arm")
    return component == 0 ? &v->lever_arm_x_m
                          : (component == 1 ? &v->lever_arm_y_m : &v->lever_arm_z_m);
  if (effect == "tip_mass") return &v->tip_mass_kg;
  if (effect == "rod_length") return &v->rod_length_m;
  if (effect == "large_deflection") return &v->large_deflection;
  if (effect == "higher_modes") return &v->higher_modes;
  if (effect == "contact_friction") return &v->friction_mu;
  FEELER_CHECK(false) << "unknown effect " << effect;
  return nullptr;
}

// The factor from a candidate's internal value (a scale of the configured
// coefficients) to the value reported (the rod's coefficient); 0: none.
double ModelValueUnit(const config::SystemConfig& model, const std::string& effect) {
  if (effect == "quadratic_drag") return model.rod.drag_coefficient;
  if (effect == "added_mass") return model.rod.added_mass_coefficient;
  return 0.0;
}

// Per channel and fold: Σ z² and the row count.
struct FoldSums {
  std::vector<std::array<double, kNumChannels>> sum, count;
  std::array<double, kNumChannels> tau{1.0, 1.0, 1.0, 1.0, 1.0, 1.0};
  double prior_cost = 0.0;  ///< The FT zero's prior (moment channel, whole log).
};

FoldSums Sums(const ReplayResult& r, int folds) {
  FoldSums s;
  s.sum.assign(folds, {});
  s.count.assign(folds, {});
  const double T = std::max(1e-9, r.duration_s);
  for (int c = 0; c < kNumChannels; ++c)
    for (const ResidualRow& row : r.channels[c]) {
      const int k = std::clamp(static_cast<int>(folds * row.t_s / T), 0, folds - 1);
      s.sum[k][c] += row.z * row.z;
      s.count[k][c] += 1.0;
    }
  s.prior_cost = r.zero_offset_cost;
  return s;
}

// The integrated autocorrelation time of a channel's residual (1 + 2 Σ ρ_k
// over the lags up to the first ρ_k ≤ 0, at most 50): correlated residuals
// carry fewer independent samples than rows, and every cost of the channel
// is divided by it (a quasi-likelihood), so that a fit to correlated noise
// does not pass for a gain.
double CorrelationTime(const std::vector<ResidualRow>& rows) {
  const size_t n = rows.size();
  if (n < 16) return 1.0;
  double mean = 0.0, var = 0.0;
  for (const ResidualRow& r : rows) mean += r.z;
  mean /= n;
  for (const ResidualRow& r : rows) var += (r.z - mean) * (r.z - mean);
  if (!(var > 0)) return 1.0;
  double tau = 1.0;
  for (size_t k = 1; k <= 50 && k < n / 4; ++k) {
    double acc = 0.0;
    for (size_t i = k; i < n; ++i) acc += (rows[i].z - mean) * (rows[i - k].z - mean);
    const double rho = acc / var;
    if (rho <= 0) break;
    tau += 2.0 * rho;
  }
  return tau;
}

// The moment channel's noise level from the log itself, as a scale of the
// configured σ: the finest Haar octave of the residual (pairs of consecutive
// frames, d = (z_a − z_b)/√2) holds the stream's white noise and little of a
// model error, whose residual is smooth at the frame rate. The median of d²
// over 0.4549 (the median of χ²₁) resists the few pairs that straddle a step.
double NoiseScale(const std::vector<ResidualRow>& rows, double frame_rate_hz,
                  double min_scale) {
  if (!(frame_rate_hz > 0)) return 1.0;
  const double max_gap_s = 1.5 / frame_rate_hz;
  std::vector<double> d2;
  for (size_t i = 0; i + 1 < rows.size(); i += 2) {
    if (rows[i + 1].t_s - rows[i].t_s > max_gap_s) {
      --i;  // Start the next pair at i + 1.
      continue;
    }
    const double d = rows[i].z - rows[i + 1].z;
    d2.push_back(0.5 * d * d);
  }
  if (d2.size() < 50) return 1.0;
  const size_t mid = d2.size() / 2;
  std::nth_element(d2.begin(), d2.begin() + mid, d2.end());
  const double s = std::sqrt(d2[mid] / 0.4549);
  return std::isfinite(s) ? std::clamp(s, min_scale, 1.0) : 1.0;
}

// Cost of fold k (and per channel) with the model's row counts, each channel
// divided by its correlation time.
double FoldCost(const FoldSums& s, const FoldSums& base, int k, int channel = -1) {
  double j = 0.0;
  for (int c = 0; c < kNumChannels; ++c) {
    if (channel >= 0 && c != channel) continue;
    const double n0 = base.count[k][c];
    if (n0 == 0) continue;
    j += (s.count[k][c] > 0 ? n0 * s.sum[k][c] / s.count[k][c] : n0) / base.tau[c];
    // The zero offset's prior cost, shared among the folds by their rows,
    // divided by the channel's τ as its rows are: the replay profiles the
    // offset out of rows + prior with equal weights, and that offset is the
    // optimum only of the cost that weighs them so. With the prior at full
    // weight and the rows at 1/τ, the prior pulled the candidates that move
    // the residual's mean: a drift makes the model's residual a ramp, τ 30
    // (pool_wall, 1e-4 N·m/s; 1.2 detrended), and its fit came out +20 to
    // +29 % high.
    if (c == kMoment && s.prior_cost > 0) {
      double all = 0.0;
      for (const auto& count : base.count) all += count[kMoment];
      j += s.prior_cost * n0 / all / base.tau[c];
    }
  }
  return j;
}

// Rows per fold, each channel divided by its correlation time.
double FoldRows(const FoldSums& base, int k, int channel = -1) {
  double n = 0.0;
  for (int c = 0; c < kNumChannels; ++c)
    if (channel < 0 || c == channel) n += base.count[k][c] / base.tau[c];
  return n;
}

// Quadratic through the three grid points nearest x (sorted grid).
double Interpolate(const std::vector<double>& x, const std::vector<double>& y,
                   double at) {
  const size_t n = x.size();
  if (n < 3) return y.front();
  size_t i = std::lower_bound(x.begin(), x.end(), at) - x.begin();
  i = std::clamp<size_t>(i, 1, n - 2);
  if (i + 1 < n && i > 1 && std::abs(x[i - 2] - at) < std::abs(x[i + 1] - at)) --i;
  const double x0 = x[i - 1], x1 = x[i], x2 = x[i + 1];
  const double l0 = (at - x1) * (at - x2) / ((x0 - x1) * (x0 - x2));
  const double l1 = (at - x0) * (at - x2) / ((x1 - x0) * (x1 - x2));
  const double l2 = (at - x0) * (at - x1) / ((x2 - x0) * (x2 - x1));
  return l0 * y[i - 1] + l1 * y[i] + l2 * y[i + 1];
}

// Minimum of y over the grid, refined by the parabola through its neighbours.
double ArgMin(const std::vector<double>& x, const std::vector<double>& y) {
  const size_t i = std::min_element(y.begin(), y.end()) - y.begin();
  if (i == 0 || i + 1 == x.size()) return x[i];
  const double d1 = (y[i + 1] - y[i - 1]) / (x[i + 1] - x[i - 1]);
  const double d2 =
      2.0 *
      ((y[i + 1] - y[i]) / (x[i + 1] - x[i]) - (y[i] - y[i - 1]) / (x[i] - x[i - 1])) /
      (x[i + 1] - x[i - 1]);
  if (!(d2 > 0)) return x[i];
  return std::clamp(x[i] - d1 / d2, x[i - 1], x[i + 1]);
}

// Whether the motion capture shows the body tilting (roll or pitch) beyond
// its attitude noise: the RMS of the tilt angle of R_WM e_z about its mean
// above 3 σ_rad. Without it the lever arm's z enters no channel (the
// accelerometer sees p_BM through ω̇×p + ω×(ω×p), which for a rotation
// about z_B is blind to p_z; positions shift by R p_z e_z = p_z e_z, a
// constant), only through the attitude noise R̃ p_BM, which would pull it
// towards 0.
bool TiltObserved(const LogData& data, const config::SystemConfig& model) {
  if (data.mocap.size() < 16) return false;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const io::MocapRow& r : data.mocap) mean += r.q_WM * Eigen::Vector3d::UnitZ();
  mean.normalize();
  double ss = 0.0;
  for (const io::MocapRow& r : data.mocap) {
    const double c = std::clamp(mean.dot(r.q_WM * Eigen::Vector3d::UnitZ()), -1.0, 1.0);
    ss += std::acos(c) * std::acos(c);
  }
  const double rms = std::sqrt(ss / data.mocap.size());
  return rms > 3.0 * std::sqrt(2.0) * model.sensors.mocap.noise_std_rad;
}

// Whether the motion capture shows the body's heading varying beyond its
// attitude noise: the RMS of the yaw about its circular mean above 3 √2
// σ_rad, as TiltObserved. Without it, or a tilt, the lever arm's x and y
// enter no channel but through that noise: a constant R_WB shifts every pose and
// contact point alike, and the accelerometer's ω̇×p + ω×(ω×p) is the yaw
// noise's (pool_wall, corner, pillar: 3.4–4.3 mrad against 8.5; calib_yaw
// 143 mrad). Fitted there, x and y came out 41–46 mm from the
// accelerometer's residual, and the contact-force rows at that value moved
// with the scored set (pool_wall drift 2e-4 N·m/s, seed 3: penalised gain
// +4.0).
bool HeadingObserved(const LogData& data, const config::SystemConfig& model) {
  if (data.mocap.size() < 16) return false;
  std::vector<double> yaw;
  yaw.reserve(data.mocap.size());
  double c = 0.0, s = 0.0;
  for (const io::MocapRow& r : data.mocap) {
    const Eigen::Vector3d x = r.q_WM * Eigen::Vector3d::UnitX();
    yaw.push_back(std::atan2(x.y(), x.x()));
    c += std::cos(yaw.back());
    s += std::sin(yaw.back());
  }
  const double mean = std::atan2(s, c);
  double ss = 0.0;
  for (double y : yaw) {
    const double d = std::remainder(y - mean, 2.0 * M_PI);
    ss += d * d;
  }
  const double rms = std::sqrt(ss / yaw.size());
  return rms > 3.0 * std::sqrt(2.0) * model.sensors.mocap.noise_std_rad;
}

}  // namespace

// What each candidate acts on (EffectCandidate::acts): the channels its
// parameters enter through the effect's physics, as SYSTEM.md §10 and the
// replay define it (replay.h). A channel left out is one the effect does not
// reach, or reaches only through which frames are scored or the fused line's
// position (a shift common to the taps), not through what a frame measures
// or predicts there.
const std::vector<EffectCandidate>& Catalogue() {
  constexpr uint8_t M = kMeasuredSide, P = kPredictedSide;
  static const std::vector<EffectCandidate> c = {
      {"encoder_offset",
       "offset",
       "ticks",
       24.0,
       -1e300,
       1e300,
       false,
       1,
       {{kMotor, M, "the decoded θ moves by the offset against the servo's response"},
        {kContactNormal, M, "the points are placed at the decoded θ + ψ"},
        {kContactForce, M, "θ rotates the wall's normal into A: α turns by the offset"}}},
      {"time_offset",
       "offset",
       "s",
       0.06,
       -1e300,
       1e300,
       false,
       1,
       {{kMotor, M, "θ is sampled at the frame's instant, the servo run to it"},
        {kMoment, P, "the rod is driven by θ* and the base's motion up to that instant"},
        {kContactNormal, M, "the pose at the frame's instant places the point"},
        {kContactForce, M, "the yaw at that instant rotates the normal into A"}}},
      {"stiffness_scale",
       "scale",
       "EI/EI_model",
       0.3,
       0.3,
       3.0,
       false,
       1,
       {{kMoment, P,
         "c = 3EI/L: the free rod's resonance and gain, ψ = Γ/c at a restart"},
        {kContactNormal, M, "ψ = Γ/c places the tip along its arc"}}},
      {"ft_bias_drift",
       "rate",
       "N·m/s",
       6e-4,
       -1e300,
       1e300,
       false,
       1,
       {{kMoment, M, "Mz is corrected by the drift's ramp"},
        {kContactNormal, M, "the corrected Γ sets ψ and so the tip's place"},
        {kContactForce, M, "Fy is corrected by drift / L · t: the force turns in A"}}},
      {"quadratic_drag",
       "rod_drag_coefficient",
       "C_D",
       3.0,
       0.0,
       5.0,
       false,
       1,
       {{kMoment, P, "the free rod's drag from the sweep and the base's motion"},
        {kContactNormal, M,
         "the detector's free rod holds the drag: which frames are contacts, the taps"}}},
      {"added_mass",
       "rod_added_mass_coefficient",
       "C_A",
       3.0,
       0.0,
       5.0,
       false,
       1,
       {{kMoment, P, "the free rod's inertia against θ̈ and the base's acceleration"},
        {kContactNormal, M,
         "the detector's free rod holds that inertia: which frames are contacts"}}},
      {"motor_backlash",
       "dead_band",
       "rad",
       0.03,
       0.0,
       0.05,
       false,
       1,
       {{kMoment, P, "the rod is driven through the dead band, behind the servo"},
        {kContactNormal, M,
         "the rod's angle within ±b/2 of the encoder's: the points' σ"}}},
      {"tip_sphere_radius",
       "radius",
       "m",
       0.02,
       0.0,
       0.03,
       false,
       1,
       {{kMoment, P, "the sphere's drag (∝ r²) and added mass (∝ r³) on the free rod"},
        {kContactNormal, M, "the point lies r from the tip's centre along the normal"}}},
      {"mocap_lever_arm",
       "p_BM",
       "m",
       0.3,
       -1e300,
       1e300,
       false,
       3,
       {{kMoment, P, "the base's velocity and acceleration from the body's pose"},
        {kContactNormal, M, "the body's position is the marker's less R_WB p_BM"},
        {kImuAccel, P, "the marker's acceleration moved to B: ω̇ × p + ω × (ω × p)"},
        {kContactForce, M,
         "R_WB p_BM turns with the heading: the line's tilt, the slip"}},
       // x and y enter through R_WB p_BM, which a yaw, a pitch or a roll
       // turns; z only through a tilt (a yaw about z_B leaves p_z e_z fixed).
       {kNeedsHeading | kNeedsTilt, kNeedsHeading | kNeedsTilt, kNeedsTilt},
       // Fitted on the accelerometer's channel (see fit_candidate's caller;
       // the gyro's rows do not move with p_BM: ComposeRows takes them
       // from the reference, a constant in the fit's cost).
       1u << kImuAccel},
      {"tip_mass",
       "mass",
       "kg",
       0.0012,
       0.0001,
       0.01,
       false,
       1,
       {{kMoment, P, "the lumped rod's mass: its inertia and resonance"},
        {kContactNormal, M,
         "the detector's free rod holds that mass: which frames are contacts"}}},
      {"rod_length",
       "length",
       "m",
       0.08,
       0.2,
       1.0,
       false,
       1,
       {{kMoment, P, "c = 3EI/L and the lumped m L²: the free rod's gain and resonance"},
        {kContactNormal, M, "the contact chord places the tip"}}},
      {"large_deflection",
       "on",
       "switch",
       1.0,
       0.0,
       1.0,
       true,
       1,
       {{kMoment, P, "the elastica's statics: ψ from Γ at a restart, its stiffening"},
        {kContactNormal, M, "the tip moves inward along the rod as it bends"}}},
      {"higher_modes",
       "on",
       "switch",
       1.0,
       0.0,
       1.0,
       true,
       1,
       {{kMoment, P, "the free rod through the modal model: the higher modes' ringing"}}},
      {"contact_friction",
       "mu",
       "1",
       1.0,
       0.0,
       1.0,
       false,
       1,
       {{kContactForce, P, "the lean −atan(μ ŝ) of the force from the wall's normal"}}},
  };
  return c;
}

bool CheckDeclarations(const std::vector<EffectCandidate>& candidates,
                       std::string* error) {
  for (const EffectCandidate& c : candidates) {
    if (c.acts.empty())
      return common::Fail(error, "candidate '" + c.effect +
                                     "' declares no channel its parameters act on");
    uint32_t seen = 0;
    for (const ChannelAct& a : c.acts) {
      if (a.channel < 0 || a.channel >= kNumChannels)
        return common::Fail(error, "candidate '" + c.effect + "' declares channel " +
                                       std::to_string(a.channel) + " (no such channel)");
      const uint32_t bit = 1u << a.channel;
      if (seen & bit)
        return common::Fail(error, "candidate '" + c.effect + "' declares channel " +
                                       ChannelName(a.channel) + " twice");
      seen |= bit;
      if ((a.sides & (kMeasuredSide | kPredictedSide)) == 0 ||
          (a.sides & ~(kMeasuredSide | kPredictedSide)) != 0)
        return common::Fail(error, "candidate '" + c.effect + "', channel " +
                                       ChannelName(a.channel) +
                                       ": the side must be measured, predicted or both");
      if (a.reason.empty())
        return common::Fail(error, "candidate '" + c.effect + "', channel " +
                                       ChannelName(a.channel) + ": no reason given");
    }
    if (!c.needs.empty() && static_cast<int>(c.needs.size()) != c.components)
      return common::Fail(
          error, "candidate '" + c.effect + "' gives " + std::to_string(c.needs.size()) +
                     " motion needs for " + std::to_string(c.components) + " components");
    for (const uint8_t need : c.needs)
      if ((need & ~(kNeedsTilt | kNeedsHeading)) != 0)
        return common::Fail(error, "candidate '" + c.effect + "': unknown motion need");
    if ((c.fit_channels & ~seen) != 0)
      return common::Fail(error, "candidate '" + c.effect +
                                     "' is fitted on a channel it does not declare");
  }
  return true;
}

uint32_t OwnRows(const EffectCandidate& candidate) {
  uint32_t mask = 0;
  for (const ChannelAct& a : candidate.acts)
    if (a.channel != kContactForce || (a.sides & kMeasuredSide)) mask |= 1u << a.channel;
  return mask;
}

uint32_t PredictedRows(const EffectCandidate& candidate) {
  uint32_t mask = 0;
  for (const ChannelAct& a : candidate.acts)
    if (a.channel == kContactForce && a.sides == kPredictedSide) mask |= 1u << a.channel;
  return mask;
}

ReplayResult ComposeRows(ReplayResult own, const ReplayResult& ref, uint32_t own_mask,
                         uint32_t predicted_mask, double mu) {
  for (int c = 0; c < kNumChannels; ++c) {
    if (own_mask & (1u << c)) continue;
    own.channels[c] = ref.channels[c];
    if (c == kMoment) {
      own.zero_offset_N_m = ref.zero_offset_N_m;
      own.zero_offset_cost = ref.zero_offset_cost;
      own.moment_pred = ref.moment_pred;
    } else if (c == kImuGyro) {
      own.imu_gyro_bias = ref.imu_gyro_bias;
      own.imu_row_acf[0] = ref.imu_row_acf[0];
    } else if (c == kImuAccel) {
      own.imu_accel_bias = ref.imu_accel_bias;
      own.imu_row_acf[1] = ref.imu_row_acf[1];
    } else if (c == kContactForce) {
      own.force_rows = ref.force_rows;
      own.zero_force_N = ref.zero_force_N;
      if (predicted_mask & (1u << c)) SetFriction(mu, &own);
    }
  }
  return own;
}

bool DiagnoseOptions::IsValid(std::string* error) const {
  if (!CheckDeclarations(Catalogue(), error)) return false;
  if (folds < 2 || folds > 50) return common::Fail(error, "folds must be in [2, 50]");
  if (coarse_points < 5 || coarse_points % 2 == 0)
    return common::Fail(error, "coarse_points must be odd and >= 5");
  if (max_selected < 1) return common::Fail(error, "max_selected must be >= 1");
  if (!(min_noise_scale > 0 && min_noise_scale <= 1))
    return common::Fail(error, "min_noise_scale must be in (0, 1]");
  if (!(moved_channel_z2 >= 0) || !std::isfinite(moved_channel_z2))
    return common::Fail(error, "moved_channel_z2 must be finite and >= 0");
  if (fine_points < 3 || fine_points % 2 == 0)
    return common::Fail(error, "fine_points must be odd and >= 3");
  if (!spectrum.IsValid(error)) return false;
  for (const CandidateValue& cv : evaluate) {
    const EffectCandidate* cand = nullptr;
    for (const EffectCandidate& c : Catalogue())
      if (c.effect == cv.effect) cand = &c;
    if (!cand) return common::Fail(error, "evaluate: unknown effect '" + cv.effect + "'");
    if (static_cast<int>(cv.values.size()) != cand->components)
      return common::Fail(
          error, "evaluate: " + cv.effect + " takes " + std::to_string(cand->components) +
                     " value(s), got " + std::to_string(cv.values.size()));
    for (double x : cv.values) {
      if (!std::isfinite(x))
        return common::Fail(error, "evaluate: " + cv.effect + " has a non-finite value");
      if (cand->discrete && x != 0.0 && x != 1.0)
        return common::Fail(error, "evaluate: " + cv.effect + " is a switch: 0 or 1");
    }
  }
  if (evaluate_only && evaluate.empty())
    return common::Fail(error, "evaluate_only without a value to evaluate");
  for (const std::string& e : effects) {
    bool known = false;
    for (const EffectCandidate& c : Catalogue()) known = known || c.effect == e;
    if (!known) {
      std::string list;
      for (const EffectCandidate& c : Catalogue())
        list += (list.empty() ? "" : ", ") + c.effect;
      return common::Fail(error, "unknown effect '" + e + "' (known: " + list + ")");
    }
  }
  return replay.IsValid(error) && gap.IsValid(error);
}

bool Diagnose(const LogData& data, const config::SystemConfig& model,
              const DiagnoseOptions& o, DiagnosisResult* result, std::string* error) {
  *result = DiagnosisResult();
  if (!o.IsValid(error)) return false;
  const auto t0 = std::chrono::steady_clock::now();
  const int K = o.folds;
  const EffectValues v0 = ModelValues(model);
  result->baseline = Replay(data, model, v0, o.replay);
  result->replays = 1;
  result->noise_scale.fill(1.0);
  if (o.calibrate_noise)
    result->noise_scale[kMoment] =
        NoiseScale(result->baseline.channels[kMoment], result->baseline.frame_rate_hz,
                   o.min_noise_scale);
  // The noise floor measures the gap (energy beyond the noise) and so the
  // closures; the likelihood gains and the cells keep the configured σ.
  std::array<double, kNumChannels> floor2;
  for (int c = 0; c < kNumChannels; ++c)
    floor2[c] = result->noise_scale[c] * result->noise_scale[c];
  // Every replay after the baseline goes through here, and only a replay
  // run counts (a candidate acting on no channel's own rows, the friction,
  // is scored on the reference's rows without one).
  auto replay = [&](const EffectValues& w) {
    ++result->replays;
    return Replay(data, model, w, o.replay, &result->baseline.contact);
  };
  result->before = ComputeGapGrid(result->baseline, o.gap);
  FoldSums base = Sums(result->baseline, K);
  for (int c = 0; c < kNumChannels; ++c)
    base.tau[c] = CorrelationTime(result->baseline.channels[c]);
  result->correlation_time = base.tau;
  double n_rows = 0.0, n_eff = 0.0;
  for (int k = 0; k < K; ++k) {
    for (int c = 0; c < kNumChannels; ++c) n_rows += base.count[k][c];
    n_eff += FoldRows(base, k);
  }
  for (int k = 0; k < K; ++k) {
    double nk = 0.0;
    for (int c = 0; c < kNumChannels; ++c) nk += base.count[k][c];
    if (nk < 20)
      return common::Fail(error, "the log is too short for " + std::to_string(K) +
                                     " folds (fewer than 20 residual rows in fold " +
                                     std::to_string(k + 1) + ")");
  }
  result->rows = static_cast<int64_t>(n_rows);
  const double penalty1 = std::log(std::max(2.0, n_eff));
  result->penalty_per_parameter = penalty1;

  // In water the single-mode rod's lumped mass is the tip's plus the added
  // mass: one number, whose change the added mass (SYSTEM.md §10) names; the
  // tip mass is a candidate in air, where the added mass is 0.1 % of it.
  const bool in_water = model.medium == "water";
  std::vector<EffectCandidate> cands;
  for (const EffectCandidate& c : Catalogue())
    if ((o.effects.empty() ||
         std::find(o.effects.begin(), o.effects.end(), c.effect) != o.effects.end()) &&
        !(in_water && c.effect == "tip_mass"))
      cands.push_back(c);
  // The rod's second mode (the modal model's frequency equation with the
  // model's masses and stiffness) is seen only by a stream whose Nyquist
  // frequency lies above it: below its resonance the higher modes add a
  // quasi-static share to the first mode's moment gain, which the stiffness
  // and the tip mass fit as well, and a mode above the Nyquist frequency
  // reaches the stream only aliased (48 Hz onto 29 Hz at 77 Hz), which a
  // sensor's anti-aliasing filter removes and the simulator's instantaneous
  // sampling keeps: no evidence the diagnosis takes. Not fitted there, nor
  // within 10 % below the Nyquist frequency: the frames' intervals spread by
  // ±18 % about the period (5–95 %, the stream's jitter), and a line that
  // close to it folds onto itself on part of the frames (the water chirp's
  // 38.8 Hz against 38.4–38.8 Hz at 77 Hz, the mean rate varying by seed).
  for (size_t i = 0; i < cands.size(); ++i) {
    if (cands[i].effect != "higher_modes") continue;
    const model::ModalRodDynamics modes(model.rod, model.tip, model.model,
                                        model.fluid_density(), 2);
    const double f2 = modes.omega(1) / 6.283185307179586;
    const double nyquist = 0.5 * result->baseline.frame_rate_hz;
    if (!(0.9 * nyquist > f2)) {
      char buf[160];
      std::snprintf(
          buf, sizeof buf,
          "not observable: second mode at %.1f Hz %s the stream's Nyquist %.1f Hz", f2,
          f2 >= nyquist ? "above" : "within 10 % below", nyquist);
      result->not_observable.push_back({cands[i].effect, buf});
      cands.erase(cands.begin() + i);
    }
    break;
  }
  // Friction leans the contact force from the wall's normal; only the
  // contact-force channel sees it (replay.h). A bench log has no wall: the
  // candidate is not offered there (as the tip mass in water). A mission log
  // without rows in that channel (no tip contact on a stretch of wall that
  // the other taps resolve) is told so: no value of μ changes a residual.
  for (size_t i = 0; i < cands.size(); ++i) {
    if (cands[i].effect != "contact_friction") continue;
    if (data.bench) {
      cands.erase(cands.begin() + i);
    } else if (result->baseline.channels[kContactForce].empty()) {
      result->not_observable.push_back(
          {cands[i].effect,
           "not observable: no contact-force rows (no tip contact on a stretch of "
           "wall that the other taps resolve)"});
      cands.erase(cands.begin() + i);
    }
    break;
  }
  int total = static_cast<int>(o.evaluate.size());
  if (!o.evaluate_only)
    for (const EffectCandidate& c : cands)
      total +=
          c.discrete ? 1 : c.components * (o.coarse_points + o.fine_points) + o.folds;
  int done = 0;
  const bool tilt = TiltObserved(data, model);
  const bool heading = HeadingObserved(data, model);
  // The components a log cannot show: those whose motion need
  // (EffectCandidate::needs) it does not meet; the lever arm's z without
  // tilt, its x and y without the heading or the tilt varying (a pitch or
  // roll turns R_WB p_BM and puts ω̇ × p_BM into the accelerometer's rows as
  // a yaw does).
  const uint8_t shown = (tilt ? kNeedsTilt : 0) | (heading ? kNeedsHeading : 0);
  auto blind_component = [&](const EffectCandidate& cand, int comp) {
    const uint8_t need =
        comp < static_cast<int>(cand.needs.size()) ? cand.needs[comp] : uint8_t{0};
    return need != 0 && (need & shown) == 0;
  };
  // The rows a candidate is scored on at `w` against the reference rows
  // `ref`: its replay's in the channels it acts on, ref's elsewhere
  // (ComposeRows). Without it the contact-force channel, whose prediction is
  // the friction's lean alone, moved with every candidate that moves the
  // contact points (which frames are scored, the fused line the angle is
  // measured against), and on a turning ROV that moved set closed the
  // channel's own mismatch: calib_yaw seed 1 (clean, 20 s) named a rod
  // length of 0.476 m (−3 %) by a contact-force gap of 361 → −32 while the
  // moment's rose 74 → 176. A candidate that acts on no channel's own rows
  // (the friction: the contact force's predicted side alone) needs no
  // replay: ref's measured side at its μ.
  auto scored = [&](const EffectCandidate& cand, const EffectValues& w,
                    const ReplayResult& ref) {
    const uint32_t own = OwnRows(cand);
    return ComposeRows(own != 0 ? replay(w) : ref, ref, own, PredictedRows(cand),
                       w.friction_mu);
  };

  // Scores fold k of `fit` with `sk` (the replay at the fold's value)
  // against `ref`: each channel's cost floored at its noise (fit_candidate
  // says why), the gaps per channel against the noise floor.
  auto score_fold = [&](EffectFit* fit, const FoldSums& sk, const FoldSums& ref, int k,
                        double* heldout_before, double* heldout_after) {
    if (fit->channel_gap_before.empty()) {
      fit->channel_gap_before.assign(kNumChannels, 0.0);
      fit->channel_gap_after.assign(kNumChannels, 0.0);
    }
    for (int c = 0; c < kNumChannels; ++c) {
      const double after = FoldCost(sk, base, k, c), before = FoldCost(ref, base, k, c);
      const double floor_rows = floor2[c] * FoldRows(base, k, c);
      *heldout_after += std::max(after, floor_rows);
      *heldout_before += std::max(before, floor_rows);
      fit->channel_gap_after[c] += after / floor2[c] - FoldRows(base, k, c);
      fit->channel_gap_before[c] += before / floor2[c] - FoldRows(base, k, c);
    }
  };
  // The gap (per channel the held-out energy beyond the noise, channels
  // below the noise counting 0) and the closure, over every channel and over
  // the channels the candidate moves: those whose held-out cost it changes
  // by at least o.moved_channel_z2 (one z² unit: one noise sample's worth).
  // A channel the candidate leaves as it was (the replay computes it without
  // the parameter: the IMU for a stiffness, θ for a drag) holds a gap that
  // no value of it closes, and that gap is the replay's own mismatch there:
  // on pool_wall (seed 3001) the stiffness 0.94 closed 28 % of the moment
  // channel's gap but 20 % of the sum, the IMU gyro's 37 z² units included.
  auto close = [&](EffectFit* fit) {
    fit->channel_counted.assign(kNumChannels, false);
    fit->gap_before = fit->gap_after = fit->gap_before_all = fit->gap_after_all = 0.0;
    for (int c = 0; c < kNumChannels; ++c) {
      const double b = std::max(0.0, fit->channel_gap_before[c]);
      const double a = std::max(0.0, fit->channel_gap_after[c]);
      fit->gap_before_all += b;
      fit->gap_after_all += a;
      const bool moved = std::abs(fit->channel_gap_after[c] -
                                  fit->channel_gap_before[c]) >= o.moved_channel_z2;
      fit->channel_counted[c] = !o.closure_over_moved_channels || moved;
      if (!fit->channel_counted[c]) continue;
      fit->gap_before += b;
      fit->gap_after += a;
    }
    auto share = [](double before, double after) {
      return before > 0 ? (before - after) / before : 0.0;
    };
    fit->closure = share(fit->gap_before, fit->gap_after);
    fit->closure_all = share(fit->gap_before_all, fit->gap_after_all);
  };
  // Gain, penalty, gap, closure and the significance rule of a scored fit.
  auto finish = [&](EffectFit* fit, double heldout_before, double heldout_after,
                    int parameters) {
    fit->heldout_gain = heldout_before - heldout_after;
    fit->penalty = std::max(1, parameters) * penalty1;
    fit->penalised_gain = fit->heldout_gain - fit->penalty;
    close(fit);
    fit->significant =
        parameters > 0 && fit->penalised_gain > 0 && fit->closure >= o.min_closure;
  };

  // Fits `cand` with the other parameters at `start` and scores it held
  // out against `ref` (the replay at `start`); values in internal units.
  auto fit_candidate = [&](const EffectCandidate& cand, const EffectValues& start,
                           const ReplayResult& ref_rows, const FoldSums& ref,
                           int component = 0, double* coarse_range = nullptr,
                           int fit_mask = -1) {
    // The cost the parameter is fitted to: the channels of fit_mask (bit c:
    // channel c; -1: all); the held-out scores below take every channel.
    auto fit_cost = [&](const FoldSums& s, int k) {
      if (fit_mask < 0) return FoldCost(s, base, k);
      double j = 0.0;
      for (int c = 0; c < kNumChannels; ++c)
        if (fit_mask & (1 << c)) j += FoldCost(s, base, k, c);
      return j;
    };
    EffectValues v = start;
    const double p0 = *Parameter(&v, cand.effect, component);
    auto run = [&](double p) {
      EffectValues w = start;
      *Parameter(&w, cand.effect, component) = p;
      if (o.progress)
        o.progress(std::min(0.99, static_cast<double>(++done) / std::max(1, total)));
      return Sums(scored(cand, w, ref_rows), K);
    };
    auto grid = [&](double lo, double hi, int points) {
      std::vector<double> x(points);
      for (int i = 0; i < points; ++i) x[i] = lo + (hi - lo) * i / (points - 1);
      return x;
    };
    std::vector<double> xf;
    std::vector<FoldSums> sf;
    if (cand.discrete) {
      // A switch: the model's setting and the other one.
      xf = {0.0, 1.0};
      for (double p : xf) sf.push_back(p == p0 ? ref : run(p));
    } else {
      const double lo = std::max(cand.min_value, p0 - cand.half_range);
      const double hi = std::min(cand.max_value, p0 + cand.half_range);
      std::vector<double> xc = grid(lo, hi, o.coarse_points);
      std::vector<double> yc;
      for (double p : xc) {
        const FoldSums s = run(p);
        double j = 0.0;
        for (int k = 0; k < K; ++k) j += fit_cost(s, k);
        yc.push_back(j);
      }
      const size_t ic = std::min_element(yc.begin(), yc.end()) - yc.begin();
      if (coarse_range) *coarse_range = *std::max_element(yc.begin(), yc.end()) - yc[ic];
      const double step = xc[1] - xc[0];
      const double flo = std::max(lo, xc[ic] - step), fhi = std::min(hi, xc[ic] + step);
      xf = grid(flo, fhi, o.fine_points);
      for (double p : xf) sf.push_back(run(p));
    }
    // A switch takes the better of its two settings; a parameter the
    // parabola's minimum.
    auto argmin = [&](const std::vector<double>& y) {
      if (!cand.discrete) return ArgMin(xf, y);
      return xf[std::min_element(y.begin(), y.end()) - y.begin()];
    };
    auto at = [&](const std::vector<double>& y, double p) {
      if (!cand.discrete) return Interpolate(xf, y, p);
      return y[p == xf[0] ? 0 : 1];
    };

    // The held-out cost of fold k at p: per channel the interpolated cost,
    // floored at the channel's noise (its rows at the log's noise floor). A
    // model is not better for fitting a channel below its noise, and a
    // candidate that moves the contact points changes which of them are
    // scored (the straightness test), so a channel's cost could fall below
    // its noise, or an interpolated one below zero, without any closure:
    // pool_wall with the drag withheld (C_D 1.22) named the tip sphere at
    // 17.7 mm by a contact-channel cost interpolated to −5 400 below its
    // noise, while the drag closed both channels.
    auto floored = [&](double cost, int k, int c) {
      return std::max(cost, floor2[c] * FoldRows(base, k, c));
    };
    auto heldout_at = [&](const std::vector<FoldSums>& sums, int k, double p) {
      double j = 0.0;
      for (int c = 0; c < kNumChannels; ++c) {
        std::vector<double> tc(xf.size());
        for (size_t i = 0; i < xf.size(); ++i) tc[i] = FoldCost(sums[i], base, k, c);
        j += floored(at(tc, p), k, c);
      }
      return j;
    };
    auto heldout_ref = [&](int k) {
      double j = 0.0;
      for (int c = 0; c < kNumChannels; ++c)
        j += floored(FoldCost(ref, base, k, c), k, c);
      return j;
    };

    EffectFit fit;
    fit.effect = cand.effect;
    fit.parameter = cand.parameter;
    fit.unit = cand.unit;
    fit.model_value = p0;
    std::vector<double> total_cost(xf.size(), 0.0);
    for (size_t i = 0; i < xf.size(); ++i)
      for (int k = 0; k < K; ++k) total_cost[i] += fit_cost(sf[i], k);
    fit.value = argmin(total_cost);
    fit.channel_gap_before.assign(kNumChannels, 0.0);
    fit.channel_gap_after.assign(kNumChannels, 0.0);
    double heldout_after = 0.0, heldout_before = 0.0;
    for (int k = 0; k < K; ++k) {
      std::vector<double> train(xf.size(), 0.0);
      for (size_t i = 0; i < xf.size(); ++i)
        for (int f = 0; f < K; ++f)
          if (f != k) train[i] += fit_cost(sf[i], f);
      const double pk = argmin(train);
      fit.fold_values.push_back(pk);
      heldout_after += heldout_at(sf, k, pk);
      heldout_before += heldout_ref(k);
      for (int c = 0; c < kNumChannels; ++c) {
        std::vector<double> tc(xf.size());
        for (size_t i = 0; i < xf.size(); ++i) tc[i] = FoldCost(sf[i], base, k, c);
        fit.channel_gap_after[c] += at(tc, pk) / floor2[c] - FoldRows(base, k, c);
        fit.channel_gap_before[c] +=
            FoldCost(ref, base, k, c) / floor2[c] - FoldRows(base, k, c);
      }
    }
    double mean = 0.0;
    for (double p : fit.fold_values) mean += p;
    mean /= K;
    double ss = 0.0;
    for (double p : fit.fold_values) ss += (p - mean) * (p - mean);
    fit.sigma = std::sqrt((K - 1.0) / K * ss);
    finish(&fit, heldout_before, heldout_after, 1);
    return fit;
  };
  // A vector candidate: its components fitted one after the other, each
  // with those before it at their whole-log values (a component whose cost
  // varies over the coarse grid by less than one parameter's BIC penalty is
  // not observed and stays at the model's value); then the folds' vectors
  // are replayed and each fold is scored at its own vector, held out
  // exactly (no interpolation), against `ref`.
  auto fit_vector = [&](const EffectCandidate& cand, const EffectValues& start,
                        const ReplayResult& ref_rows, const FoldSums& ref) {
    EffectFit fit;
    fit.effect = cand.effect;
    fit.parameter = cand.parameter;
    fit.unit = cand.unit;
    EffectValues cur = start;
    std::vector<EffectValues> fold_values(K, start);
    static const char* kAxis[3] = {"_x", "_y", "_z"};
    // A candidate with fit channels (EffectCandidate::fit_channels) is
    // fitted on them when the log has rows there. The lever arm is fitted
    // through the accelerometer's channel: it sees the arm without bias,
    // while the contact points' scatter, which it also moves when the ROV
    // turns, carries the localiser's own yaw-dependent errors (on calib_yaw
    // with p_BM = (50, 20, 30) mm the contact channel alone put p_x at
    // 75–92 mm on two seeds of six, the IMU at 49–51 mm) and a jumpy cost
    // (the scored points change with p).
    int fit_mask = -1;
    if (cand.fit_channels != 0) {
      double rows = 0.0;
      for (int k = 0; k < K; ++k)
        for (int c = 0; c < kNumChannels; ++c)
          if (cand.fit_channels & (1u << c)) rows += base.count[k][c];
      if (rows > 0) fit_mask = static_cast<int>(cand.fit_channels);
    }
    for (int comp = 0; comp < cand.components; ++comp) {
      double range = 0.0;
      const double p0 = *Parameter(&cur, cand.effect, comp);
      // A component whose motion need the log does not meet (the lever
      // arm's z without tilt, its x and y without heading or tilt): not
      // fitted.
      const bool blind = blind_component(cand, comp);
      EffectFit f;
      if (!blind) {
        f = fit_candidate(cand, cur, ref_rows, ref, comp, &range, fit_mask);
      } else {
        done += o.coarse_points + o.fine_points;
      }
      const bool observed = !blind && range > std::log(std::max(2.0, n_eff));
      fit.component_names.push_back(cand.parameter + (comp < 3 ? kAxis[comp] : ""));
      fit.component_model_values.push_back(p0);
      fit.component_observable.push_back(observed);
      fit.component_values.push_back(observed ? f.value : p0);
      fit.component_sigmas.push_back(observed ? f.sigma : 0.0);
      fit.component_fold_values.push_back(observed ? f.fold_values
                                                   : std::vector<double>(K, p0));
      *Parameter(&cur, cand.effect, comp) = fit.component_values.back();
      for (int k = 0; k < K; ++k)
        *Parameter(&fold_values[k], cand.effect, comp) =
            fit.component_fold_values.back()[k];
    }
    fit.model_value = fit.component_model_values[0];
    fit.value = fit.component_values[0];
    fit.sigma = fit.component_sigmas[0];
    fit.fold_values = fit.component_fold_values[0];
    double heldout_after = 0.0, heldout_before = 0.0;
    for (int k = 0; k < K; ++k) {
      if (o.progress)
        o.progress(std::min(0.99, static_cast<double>(++done) / std::max(1, total)));
      const FoldSums sk = Sums(scored(cand, fold_values[k], ref_rows), K);
      score_fold(&fit, sk, ref, k, &heldout_before, &heldout_after);
    }
    // BIC: one ln N_eff per observed component (none observed: not
    // significant).
    int observed = 0;
    for (bool b : fit.component_observable) observed += b;
    finish(&fit, heldout_before, heldout_after, observed);
    return fit;
  };
  // A candidate at a given value (DiagnoseOptions::evaluate), in the
  // reported unit: one replay, every fold scored at that value against the
  // model, penalised by the parameters the candidate's fit would take (the
  // lever arm's z only where the body tilts, x and y where the heading varies).
  auto evaluate_at = [&](const CandidateValue& cv) {
    const EffectCandidate* cand = nullptr;
    for (const EffectCandidate& c : Catalogue())
      if (c.effect == cv.effect) cand = &c;
    EffectFit fit;
    fit.effect = cand->effect;
    fit.parameter = cand->parameter;
    fit.unit = cand->unit;
    const double unit = ModelValueUnit(model, cand->effect);
    EffectValues w = v0;
    int parameters = 0;
    static const char* kAxis[3] = {"_x", "_y", "_z"};
    for (int comp = 0; comp < cand->components; ++comp) {
      const double x = unit != 0.0 ? cv.values[comp] / unit : cv.values[comp];
      EffectValues m = v0;
      const double p0 = *Parameter(&m, cand->effect, comp);
      *Parameter(&w, cand->effect, comp) = x;
      const bool observed = !blind_component(*cand, comp);
      parameters += observed;
      if (cand->components > 1) {
        fit.component_names.push_back(cand->parameter + (comp < 3 ? kAxis[comp] : ""));
        fit.component_model_values.push_back(p0);
        fit.component_values.push_back(x);
        fit.component_sigmas.push_back(0.0);
        fit.component_fold_values.push_back(std::vector<double>(K, x));
        fit.component_observable.push_back(observed);
      }
      if (comp == 0) {
        fit.model_value = p0;
        fit.value = x;
        fit.fold_values.assign(K, x);
      }
    }
    if (o.progress)
      o.progress(std::min(0.99, static_cast<double>(++done) / std::max(1, total)));
    const FoldSums s = Sums(scored(*cand, w, result->baseline), K);
    double heldout_after = 0.0, heldout_before = 0.0;
    for (int k = 0; k < K; ++k)
      score_fold(&fit, s, base, k, &heldout_before, &heldout_after);
    finish(&fit, heldout_before, heldout_after, parameters);
    return fit;
  };
  auto fit_any = [&](const EffectCandidate& cand, const EffectValues& start,
                     const ReplayResult& ref_rows, const FoldSums& ref) {
    return cand.components > 1 ? fit_vector(cand, start, ref_rows, ref)
                               : fit_candidate(cand, start, ref_rows, ref);
  };
  // The fitted values into `values` (every component of a vector).
  auto set_fit = [&](EffectValues* values, const EffectFit& f) {
    if (f.component_values.empty()) {
      *Parameter(values, f.effect) = f.value;
      return;
    }
    for (size_t comp = 0; comp < f.component_values.size(); ++comp)
      *Parameter(values, f.effect, static_cast<int>(comp)) = f.component_values[comp];
  };
  auto by_gain = [](const EffectFit& a, const EffectFit& b) {
    return a.penalised_gain > b.penalised_gain;
  };

  for (const CandidateValue& cv : o.evaluate)
    result->evaluated.push_back(evaluate_at(cv));
  if (!o.evaluate_only)
    for (const EffectCandidate& cand : cands)
      result->ranking.push_back(fit_any(cand, v0, result->baseline, base));
  std::stable_sort(result->ranking.begin(), result->ranking.end(), by_gain);

  // Forward selection: the best significant effect joins the model at its
  // value; the candidates that gained alone are refitted on top of it, and
  // the best of those joins while it is significant against the model so
  // far (held out, penalised, closing min_closure of what is left). A
  // candidate whose gain on top of the selected ones falls below a fifth of
  // its gain alone explains the same residual: it is confounded with them.
  // Each selected effect's rows are those it was scored on at its value: its
  // replay (with the effects before it) in the channels it acts on, the rows
  // before it elsewhere. They are the next round's reference and, after the
  // last, the `after` grid and spectra: the report shows the rows the
  // selection scored, not a replay's rows in channels no selected effect
  // acts on.
  EffectValues selected_values = v0;
  ReplayResult current_rows;
  std::vector<std::string> selected_ids;
  auto select = [&](const EffectFit& f) {
    const bool first = result->selected.empty();
    result->selected.push_back(f);
    selected_ids.push_back(f.effect);
    set_fit(&selected_values, f);
    const EffectCandidate* cand = nullptr;
    for (const EffectCandidate& c : cands)
      if (c.effect == f.effect) cand = &c;
    current_rows =
        scored(*cand, selected_values, first ? result->baseline : current_rows);
  };
  if (!result->ranking.empty() && result->ranking.front().significant) {
    select(result->ranking.front());
    for (int round = 1; round < o.max_selected; ++round) {
      const FoldSums current = Sums(current_rows, K);
      std::vector<EffectFit> next;
      for (const EffectFit& solo : result->ranking) {
        if (std::find(selected_ids.begin(), selected_ids.end(), solo.effect) !=
                selected_ids.end() ||
            !(solo.penalised_gain > 0))
          continue;
        const EffectCandidate* cand = nullptr;
        for (const EffectCandidate& c : cands)
          if (c.effect == solo.effect) cand = &c;
        EffectFit f = fit_any(*cand, selected_values, current_rows, current);
        if (f.heldout_gain < 0.2 * solo.heldout_gain)
          for (EffectFit& r : result->ranking)
            if (r.effect == solo.effect &&
                std::find(r.confounded_with.begin(), r.confounded_with.end(),
                          selected_ids.back()) == r.confounded_with.end())
              r.confounded_with.push_back(selected_ids.back());
        next.push_back(f);
      }
      std::stable_sort(next.begin(), next.end(), by_gain);
      if (next.empty() || !next.front().significant) break;
      select(next.front());
    }
  }

  if (!result->selected.empty()) {
    result->after = ComputeGapGrid(current_rows, o.gap);
    result->spectra =
        ResidualSpectra(result->baseline, current_rows, o.spectrum, o.gap.max_levels);
    result->moment_after = std::move(current_rows.moment_pred);
  } else {
    result->after = result->before;
    result->spectra =
        ResidualSpectra(result->baseline, result->baseline, o.spectrum, o.gap.max_levels);
    for (ResidualSpectrum& s : result->spectra) {
      s.psd_after.clear();
      s.segments_after = 0;
    }
    result->moment_after = result->baseline.moment_pred;
  }

  // Drag and added mass are fitted as scales of the configured coefficients
  // (rod and tip alike) and reported as the rod's coefficient, the quantity
  // a bench or a handbook gives (C_D, C_A of the rod's cross-section).
  auto to_report_units = [&](EffectFit& f) {
    const double unit = ModelValueUnit(model, f.effect);
    if (unit == 0.0) return;
    f.value *= unit;
    f.sigma *= unit;
    f.model_value *= unit;
    for (double& p : f.fold_values) p *= unit;
  };
  for (EffectFit& f : result->ranking) to_report_units(f);
  for (EffectFit& f : result->selected) to_report_units(f);
  for (EffectFit& f : result->evaluated) to_report_units(f);
  result->significant_gap =
      result->before.significant_cells > 0 ||
      (!result->ranking.empty() && result->ranking.front().significant);
  result->seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (o.progress) o.progress(1.0);
  return true;
}

}  // namespace feeler::diagnosis
