#include "feeler/contact/log_localiser.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "feeler/model/measurement_model.h"

namespace feeler::contact {
namespace {

// Standard deviations above zero at which a frame's push shows it held.
constexpr double kHeldSigma = 3.0;
// Frames kept before an onset and after a release for the boundary test.
// They must hold the detector's lag: the onset fires once the moment has
// climbed on_sigma σ, on_sigma σ / (c |θ̇| Δt) frames after the touch, ≈ 7
// at a 0.2 rad/s sweep with 2 mN·m of noise (plus the noise's scatter);
// with 6 every such tap lost its first frames (recall 0.90). The boundary
// tests, not this window, end the extension (24 gives the same taps).
constexpr size_t kBoundaryFrames = 16;
// Gyro samples further apart than this (an IMU dropout) are not interpolated
// across: the frame keeps the motion capture's rate.
constexpr int64_t kMaxGyroGap = 100'000'000;
// Boundary tests: before a tap a frame is in contact when that is the more
// probable state given the geometry (the tap's loading line against the free
// rod's prediction: past the touch, the free rod would lie inside the wall)
// and its measured moment (on the line, or on the free rod's prediction);
// after a tap while holding the rod on the unloading line takes the wall
// pushing (the push is zero at the release).

// ln Φ(x) for the standard normal's distribution function. erfc underflows
// below x ≈ −37; there the asymptotic series ln Φ(x) = −x²/2 − ln(−x √(2π))
// + ln(1 − 1/x² + 3/x⁴) (absolute error in ln Φ below 3e-8 for x < −30: the
// first omitted term is 15/x⁶) keeps the
// likelihood falling with x instead of saturating.
double LogNormalCdf(double x) {
  if (x > -30.0) return std::log(0.5 * std::erfc(-x / std::sqrt(2.0)));
  const double r = 1.0 / (x * x);
  return -0.5 * x * x - std::log(-x * std::sqrt(2.0 * M_PI)) +
         std::log1p(-r + 3.0 * r * r);
}
// Frames at the start of a tap through which the touch line (the moment–angle
// relation of a contact) is drawn.
constexpr double kTouchLineFrames = 3;
// A tap's fitted unloading slope is the contact's (a tip held on a plane)
// within this many standard errors plus this fraction of the contact's slope.
constexpr double kReleaseSlopeSigma = 2.0;
constexpr double kReleaseSlopeRel = 0.1;
// A frame is on a tap's moment–angle line within this many of the line's
// residual standard deviations (at least the moment noise's).
constexpr double kLineSigma = 3.0;
// Standard errors by which a tap's loading slope must exceed a tip contact's
// at shaft_distance_ratio · L to flag a shaft contact.
constexpr double kShaftSlopeSigma = 2.0;
// A contact frame's moment has the tap's sign, or lies within this many
// moment-noise standard deviations of zero.
constexpr double kPushMargin = 2.0;
// Longest tap held for refinement; longer contacts (holds) are emitted as
// they are.
constexpr size_t kMaxTapFrames = 20000;
// Frames on each side of a contact frame whose moments estimate its wall's
// tilt out of the sweep plane (ContactLocaliser::TiltFromMoments).
constexpr size_t kTiltHalfWindow = 5;
// The held-line test (contact.held_line_test, HeldByTheWall): a tap's first
// frames from the touch on through which its held line is tested (near the
// touch the moment–angle relation is straight; over a long tap the large
// deflection and a curved wall bend it: a pillar's 35-frame taps fit no line).
constexpr size_t kHeldLineFrames = 6;
// The held line's slope in θ + yaw departs from the contact's −3EI/a by this
// standard deviation (a fraction of it): the joint moves along the wall's
// normal while the tip is held and turns the chord (the slope over the rod
// law's in θ + yaw on the plane wall 1.00–1.17, in the motor angle up to
// 1.33: docs/detection.md, "The release's bound").
constexpr double kHeldSlopeRel = 0.3;
// The standard normal's 0.999 quantile: a tap that the wall held is dropped
// by the held-line test with probability below 1e-3.
constexpr double kHeldLineZ = 3.090;

// The chi-square distribution's quantile at the standard normal's z for k
// degrees of freedom (Wilson–Hilferty; at z = 3.09 within 3 % of the exact
// value for k = 1, within 0.5 % for k ≥ 3).
double Chi2Quantile(double k, double z) {
  const double h = 2.0 / (9.0 * k);
  const double c = 1.0 - h + z * std::sqrt(h);
  return k * c * c * c;
}

// The out-of-plane tilt's sums over frame j of a tap window (skipping a
// refused frame): Σ Γ², Σ Γ·(−My), n.
template <typename Window>
void AddTilt(const Window& window, size_t j, double* s_gg, double* s_gm, int* n) {
  if (window[j].state.rejected) return;
  const double g = window[j].state.gamma;
  *s_gg += g * g;
  *s_gm += -g * window[j].sample.wrench_A[4];
  ++*n;
}

// q from the frames of [first, last) within kTiltHalfWindow of frame i.
template <typename Window>
OutOfPlane LocalTilt(const Window& window, const ContactLocaliser& loc, size_t i,
                     size_t first, size_t last) {
  double s_gg = 0, s_gm = 0;
  int n = 0;
  const size_t j0 = i >= first + kTiltHalfWindow ? i - kTiltHalfWindow : first;
  const size_t j1 = std::min(last, i + kTiltHalfWindow + 1);
  for (size_t j = j0; j < j1; ++j) AddTilt(window, j, &s_gg, &s_gm, &n);
  return loc.TiltFromMoments(s_gg, s_gm, n);
}

// The frame's q: the tap's, plus the local estimate's departure from it
// weighted as q_i = q_tap + δ_i, δ_i ~ N(0, spread_var).
template <typename Window>
OutOfPlane FrameTilt(const Window& window, const ContactLocaliser& loc, size_t i,
                     size_t first, size_t last, const OutOfPlane& tap,
                     double spread_var) {
  if (!tap.valid || spread_var <= 0.0) return tap;
  const OutOfPlane w = LocalTilt(window, loc, i, first, last);
  if (!w.valid) return tap;
  const double k = spread_var / (spread_var + w.q_var);
  OutOfPlane t = tap;
  t.q = tap.q + k * (w.q - tap.q);
  t.q_var = tap.q_var + k * w.q_var;
  return t;
}

// Whether the tap's frames from `touch` (its first frame above the release
// threshold) to `last` look held by the wall. While the wall holds the tip
// and the base turns one way at a steady rate, the held rod is quasi-static
// and its moment follows the contact's moment–angle relation, Γ = α + β θ_abs
// with β = −3EI/a in the base's absolute angle θ_abs = yaw + θ (SYSTEM.md §6;
// in the motor angle alone calib_yaw's heading turns lost 0.03 of its
// recall), the wall only pushing (β ≤ 0). A rod that the wall kicked between
// two frames and left (a touch shorter than the frame interval) rings freely
// after it: its moment departs from the free rod's by many σ, but it rises
// and falls while the base turns one way, which no held tip does.
//
// Over the first kHeldLineFrames frames from the touch (the frames that the
// onset's backward test adds before it can be free: a faint calib_yaw tap's
// three such frames fitted no line), each of variance σ_m² + β² σ_θ² (the
// moment's noise and the encoder's through the slope), two held lines:
//  - the contact's: α free, β with the prior N(−3EI/a, (kHeldSlopeRel β)²)
//    (the slope's spread on the plane wall), fitted jointly; its minimum is
//    χ² with n − 1 degrees of freedom (n frames and the prior, two unknowns);
//  - any β ≤ 0 (a tilted facet flattens the in-plane slope by 1/(1 + q²), a
//    curved wall changes it): least squares under the constraint. With the
//    fitted slope ≤ 0 its residual is χ² with n − 2 degrees of freedom; with
//    it positive the constrained fit is the flat line, χ² with n − 1 (the
//    residual of the free fit plus the slope's own χ²(1)).
// The tap is held when either is within its 0.999 quantile: a held tap is
// dropped with probability below 1e-3. Not tested across a turnaround (θ_abs
// not strictly monotone over the frames): there the base's acceleration, the
// held rod's inertia and the drag's reversal move the moment off any line (a
// corrugated crest tapped at the sweep's end read 3 mN·m apart on two frames
// at the same encoder angle).
template <typename Window>
bool HeldByTheWall(const Window& window, const ContactLocaliser& loc, size_t touch,
                   size_t last, double a) {
  const double var_m = loc.moment_std() * loc.moment_std();
  if (!(var_m > 0.0) || !(a > 0.0) || touch >= last) return true;
  const double beta_c = -3.0 * loc.EI() / a;
  const double var_theta = std::max(loc.theta_var(), 0.0);
  std::vector<double> t, g;
  for (size_t i = touch; i < last && t.size() < kHeldLineFrames; ++i) {
    const auto& r = window[i];
    if (r.state.rejected || !std::isfinite(r.state.gamma)) continue;
    // Yaw on some frames only (a pose gap): the angles do not compare.
    if (r.has_pose != window[touch].has_pose) return true;
    const double theta_abs = r.sample.theta1 + (r.has_pose ? r.pose.yaw() : 0.0);
    if (!std::isfinite(theta_abs)) return true;
    t.push_back(t.empty() ? theta_abs
                          : t.back() + std::remainder(theta_abs - t.back(), 2.0 * M_PI));
    g.push_back(r.state.gamma);
  }
  const size_t n = t.size();
  if (n < 3) return true;
  const double turn = t[1] - t[0];
  for (size_t k = 1; k < n; ++k)
    if (!((t[k] - t[k - 1]) * turn > 0.0)) return true;
  const double dof = static_cast<double>(n);
  double t_mean = 0.0, g_mean = 0.0;
  for (size_t k = 0; k < n; ++k) t_mean += t[k] / dof, g_mean += g[k] / dof;
  double s_tt = 0.0, s_tg = 0.0, s_gg = 0.0;
  for (size_t k = 0; k < n; ++k) {
    const double dt = t[k] - t_mean, dg = g[k] - g_mean;
    s_tt += dt * dt, s_tg += dt * dg, s_gg += dg * dg;
  }
  // The contact's line: with α eliminated, χ²(β) = (S_gg − 2β S_tg + β² S_tt)
  // / σ² + (β − β_c)² / σ_β², minimised over β.
  const double var_c = var_m + beta_c * beta_c * var_theta;
  const double var_beta = kHeldSlopeRel * beta_c * kHeldSlopeRel * beta_c;
  const double beta_p =
      (s_tg / var_c + beta_c / var_beta) / (s_tt / var_c + 1.0 / var_beta);
  const double chi2_c = (s_gg - 2.0 * beta_p * s_tg + beta_p * beta_p * s_tt) / var_c +
                        (beta_p - beta_c) * (beta_p - beta_c) / var_beta;
  if (chi2_c <= Chi2Quantile(dof - 1.0, kHeldLineZ)) return true;
  // Any β ≤ 0.
  const double beta_f = std::min(s_tg / s_tt, 0.0);
  const double var_f = var_m + beta_f * beta_f * var_theta;
  const double chi2_f =
      std::max(0.0, s_gg - 2.0 * beta_f * s_tg + beta_f * beta_f * s_tt) / var_f;
  const double dof_f = beta_f < 0.0 ? dof - 2.0 : dof - 1.0;
  return chi2_f <= Chi2Quantile(dof_f, kHeldLineZ);
}

using model::RotZ;

}  // namespace

size_t ReleaseByLikelihood(const std::vector<double>& push,
                           const std::vector<double>& sigma) {
  const size_t n = std::min(push.size(), sigma.size());
  // A frame without a finite push and σ carries no information: both
  // states are equally likely there (its log-likelihood terms are zero).
  // A σ of zero (no noise configured) decides by the push's sign.
  auto known = [&](size_t k) {
    return std::isfinite(push[k]) && std::isfinite(sigma[k]) && sigma[k] >= 0.0;
  };
  auto z = [&](size_t k) { return push[k] / std::max(sigma[k], 1e-12); };
  // A frame whose push is clearly positive is held, and so is every frame
  // before it (a tap is one interval): the candidates start after the last.
  size_t k0 = 0;
  for (size_t k = 0; k < n; ++k)
    if (known(k) && z(k) > kHeldSigma) k0 = k + 1;
  double ll = 0.0;
  for (size_t k = k0; k < n; ++k)
    if (known(k)) ll += LogNormalCdf(-z(k));
  double best = ll;
  size_t best_m = k0;
  for (size_t k = k0; k < n; ++k) {
    if (known(k)) ll += LogNormalCdf(z(k)) - LogNormalCdf(-z(k));
    if (ll > best) best = ll, best_m = k + 1;
  }
  return best_m;
}

LogLocaliser::LogLocaliser(const config::SystemConfig& config, FrameCallback on_frame)
    : LogLocaliser(config, std::move(on_frame), PoseSource()) {}

LogLocaliser::LogLocaliser(const config::SystemConfig& config, FrameCallback on_frame,
                           PoseSource pose_source)
    : config_(config),
      on_frame_(std::move(on_frame)),
      pose_source_(std::move(pose_source)),
      poses_(PoseBuffer::Options::FromConfig(config)),
      estimator_(config) {}

LogLocaliser::~LogLocaliser() = default;

void LogLocaliser::PushMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                             const Eigen::Quaterniond& q_WM) {
  if (pose_source_) return;
  poses_.Push(stamp_ns, p_WM, q_WM);
  counts_.mocap_outliers = poses_.outliers();
  Drain(false);
}

void LogLocaliser::PushHaptic(const sensors::HapticSample& sample) {
  pending_.push_back(sample);
  Drain(false);
}

void LogLocaliser::PushGyro(int64_t stamp_ns, const Eigen::Vector3d& w_B) {
  if (!w_B.allFinite()) return;
  if (!gyro_.empty() && stamp_ns <= gyro_.back().t_ns) return;  // out of order
  gyro_.push_back({stamp_ns, w_B});
  gyro_active_ = true;
  Drain(false);
}

bool LogLocaliser::GyroAt(int64_t t_ns, Eigen::Vector3d* w_B) const {
  // The first sample after t (the deque holds a few samples: trimmed per frame).
  size_t i = 0;
  while (i < gyro_.size() && gyro_[i].t_ns <= t_ns) ++i;
  if (i == 0 || i == gyro_.size()) {
    if (i > 0 && gyro_[i - 1].t_ns == t_ns) {
      *w_B = gyro_[i - 1].w_B;
      return true;
    }
    return false;
  }
  const GyroSample& a = gyro_[i - 1];
  const GyroSample& b = gyro_[i];
  if (b.t_ns - a.t_ns > kMaxGyroGap) return false;
  const double u = double(t_ns - a.t_ns) / double(b.t_ns - a.t_ns);
  *w_B = (1.0 - u) * a.w_B + u * b.w_B;
  return true;
}

void LogLocaliser::Finish() {
  Drain(true);
  if (tap_open_) FinalizeTap(tap_released_ ? tap_end_ : window_.size());
  Emit(window_.size());
}

void LogLocaliser::Drain(bool final) {
  while (!pending_.empty()) {
    const int64_t t = estimator_.SampleTime(pending_.front().stamp_ns);
    if (!final && !pose_source_ && !poses_.Settled(t)) {
      // Wait for the smoother's window, unless the mocap has stopped far
      // behind (then the sample has no pose anyway, once the haptic stream
      // is well ahead).
      const int64_t lead = estimator_.SampleTime(pending_.back().stamp_ns) - t;
      if (lead < static_cast<int64_t>(2e9)) break;
    }
    if (!final && gyro_active_ && gyro_.back().t_ns < t) {
      // Wait for the gyro sample after t, unless the gyro has stopped.
      const int64_t lead = estimator_.SampleTime(pending_.back().stamp_ns) - t;
      if (lead < static_cast<int64_t>(2e9)) break;
    }
    Process(pending_.front());
    pending_.pop_front();
  }
}

void LogLocaliser::Process(const sensors::HapticSample& sample) {
  Record rec;
  rec.sample = sample;
  const int64_t t_ns = estimator_.SampleTime(sample.stamp_ns);
  if (pose_source_) {
    rec.has_pose = pose_source_(t_ns, &rec.pose);
    if (!rec.has_pose) ++counts_.pose_unusable;
  } else {
    const PoseBuffer::Status st = poses_.Query(t_ns, &rec.pose);
    rec.has_pose = st == PoseBuffer::Status::kOk;
    if (!rec.has_pose) {
      ++counts_.pose_unusable;
      if (st == PoseBuffer::Status::kGap) ++counts_.pose_gap;
    }
  }
  if (rec.has_pose && gyro_active_) {
    Eigen::Vector3d w_B;
    if (GyroAt(t_ns, &w_B)) rec.pose.w_WB = rec.pose.q_WB * w_B;
  }
  // Samples before the one at or before t are not needed again (trimmed on
  // frames without a pose too: memory bounded through a mocap outage).
  while (gyro_.size() > 2 && gyro_[1].t_ns <= t_ns) gyro_.pop_front();
  rec.state = rec.has_pose ? estimator_.Update(sample, rec.pose)
                           : estimator_.UpdateWithoutPose(sample);
  rec.contact = rec.state.in_contact && !rec.state.rejected;
  counts_.gates = estimator_.gates();
  OnRecord(std::move(rec));
}

void LogLocaliser::OnRecord(Record&& rec) {
  const bool onset = rec.state.onset;
  // A refused frame inside a tap keeps the tap open (its own decision is
  // false).
  const bool contact = rec.state.in_contact;
  if (onset && tap_open_) {
    // A new tap before the last one's boundary frames were all in.
    FinalizeTap(tap_end_);
  }
  window_.push_back(std::move(rec));
  const size_t i = window_.size() - 1;
  if (onset) {
    // Emit what is older than the boundary frames of this tap.
    const size_t keep = std::min(kBoundaryFrames, i);
    Emit(i - keep);
    tap_open_ = true;
    tap_released_ = false;
    tap_begin_ = window_.size() - 1;
    return;
  }
  if (tap_open_ && !tap_released_) {
    if (!contact) {
      tap_released_ = true;
      tap_end_ = i;
    } else if (i - tap_begin_ >= kMaxTapFrames) {
      FinalizeTap(i + 1);
    }
  }
  if (tap_open_ && tap_released_ && window_.size() >= tap_end_ + kBoundaryFrames) {
    FinalizeTap(tap_end_);
  }
  if (!tap_open_ && window_.size() > kBoundaryFrames)
    Emit(window_.size() - kBoundaryFrames);
}

void LogLocaliser::FinalizeTap(size_t end) {
  const size_t begin = tap_begin_;
  tap_open_ = false;
  tap_released_ = false;
  const size_t n = end - begin;
  const config::ContactConfig& cc = config_.contact;
  const ContactLocaliser& loc = estimator_.localiser();
  // Fewer frames than a tap has, as detected or once refined: dropped as noise.
  auto drop = [&](size_t from) {
    for (size_t i = from; i < end; ++i) window_[i].contact = false;
    ++counts_.dropped_taps;
    Emit(end);
  };
  // A detection shorter than a tap is dropped as noise, unless the boundary
  // tests below extend it: a damped rod swept fast is already bent by its
  // drag and damping, and a tap at the turnaround may pass the onset test on
  // its last frame only (ζ 0.7 at 1 rad/s: 18 of 63 taps were lost so).
  if (static_cast<int>(n) < cc.min_tap_frames && !cc.refine_taps) return drop(begin);
  // The side the wall pushes the rod to: the sign of the summed residual
  // Γ − Γ_free (the sign of Γ itself can flip within a tap at the sweep's
  // turnaround, where the released rod swings back).
  double sum_r = 0;
  for (size_t i = begin; i < end; ++i)
    if (!window_[i].state.rejected)
      sum_r += window_[i].state.gamma - window_[i].state.gamma_free;
  const double sign = sum_r >= 0 ? 1.0 : -1.0;
  // Moment–angle lines over the tap: one for the loading phase (the base
  // turning into the wall) and one for the unloading phase, since the drag
  // on the rod shifts Γ with the sweep's direction.
  struct Line {
    double n = 0, st = 0, sg = 0, stt = 0, stg = 0, sgg = 0;
    void Add(double t, double g) {
      n += 1, st += t, sg += g, stt += t * t, stg += t * g, sgg += g * g;
    }
    double var_t() const { return stt / n - (st / n) * (st / n); }
    double var_g() const { return sgg / n - (sg / n) * (sg / n); }
    double cov() const { return stg / n - (st / n) * (sg / n); }
    double residual_var() const {
      return std::max(0.0, var_g() - cov() * cov() / var_t());
    }
    bool ok() const {
      return n >= 3 && var_t() > 1e-7 && var_g() > 0 && cov() < 0 &&
             cov() * cov() / (var_t() * var_g()) > 0.8;
    }
    double beta() const { return cov() / var_t(); }
    double alpha() const { return sg / n - beta() * st / n; }
    double at(double t) const { return alpha() + beta() * t; }
  } all, load, unload;
  for (size_t i = begin; i < end; ++i) {
    const Record& r = window_[i];
    if (r.state.rejected) continue;
    all.Add(r.state.theta, r.state.gamma);
    (sign * r.state.theta_dot < 0 ? load : unload).Add(r.state.theta, r.state.gamma);
  }
  double a = loc.length();
  bool shaft = false;
  if (load.ok() || all.ok()) {
    // The loading phase alone: Γ = (3EI/a)·Δθ as the base turns into the wall.
    // A shaft contact is flagged only when the slope is steeper than a tip
    // contact's at shaft_distance_ratio · L by kShaftSlopeSigma of its
    // standard error (a tap of a few frames at the sweep's turnaround fits a
    // noisy slope).
    // The slope's standard error from the line's scatter about it, but never
    // below what the moment noise alone gives: a fit over three or four
    // frames can scatter less than the noise by chance (a turnaround tap
    // fitted 0.11 mN·m against 1 mN·m of noise, and a tip contact read as a
    // shaft contact).
    const Line& fit = load.ok() ? load : all;
    const double a_fit = 3.0 * loc.EI() / -fit.beta();
    const double scatter_var = std::max(fit.n * fit.residual_var() / (fit.n - 2),
                                        loc.moment_std() * loc.moment_std());  // n ≥ 3
    const double beta_se = std::sqrt(scatter_var / (fit.n * fit.var_t()));
    const double beta_shaft = 3.0 * loc.EI() / (cc.shaft_distance_ratio * loc.length());
    if (-fit.beta() - kShaftSlopeSigma * beta_se > beta_shaft) {
      shaft = true;
      a = std::max(a_fit, 0.05 * loc.length());
    }
  }
  size_t first = begin, last = end;  // contact frames [first, last)
  if (cc.refine_taps) {
    // The wall only pushes: a frame whose moment is clearly of the other sign
    // than the tap's (the released rod swinging back, the drag of the
    // reversed sweep) is free whatever the lines say. "Other sign" counts
    // from the free rod's moment at the onset when that lies on the other
    // side already (a steady drag, a current); the free-rod prediction later
    // in the tap is not used, since it drifts from the held rod.
    const double moment_std = loc.moment_std();
    const double push_floor =
        std::min(0.0, sign * window_[begin].state.gamma_free) - kPushMargin * moment_std;
    auto pushes = [&](const Record& r) { return sign * r.state.gamma > push_floor; };
    // Onset: geometric. The loading line, fitted over the whole tap, crosses
    // the free rod's moment at the touch angle; frames past it are in contact.
    // The touch: the moment–angle relation of a contact at a, β = −3EI/a
    // (SYSTEM.md §6), through the tap's first frames. Local to the touch and
    // with the physical slope: a line fitted over the whole loading phase
    // (large deflection bends it) put the touch a frame early on one tap in
    // two at 0.5 rad/s, and a fast sweep has two or three loading frames (none
    // when the tap is detected only once the base turns back).
    const double beta_touch = -3.0 * loc.EI() / a;
    double alpha_touch = 0.0, line_n = 0.0;
    {
      double st = 0, sg = 0;
      for (size_t i = begin; i < end && line_n < kTouchLineFrames; ++i) {
        if (window_[i].state.rejected) continue;
        st += window_[i].state.theta;
        sg += window_[i].state.gamma;
        line_n += 1.0;
      }
      if (line_n > 0) alpha_touch = (sg - beta_touch * st) / line_n;
    }
    const bool touch_line = line_n > 0;
    // The geometry: d = sign (line − Γ_free) > 0 past the touch, of variance
    // the line's plus the free prediction's own (its residual σ without the
    // measurement's noise), so P(contact) = Φ(d / σ_d). The measurement:
    // contact, Γ on the line within the moment noise and the line's error;
    // free, Γ on the free prediction within its residual σ. In contact when
    // the posterior odds exceed 1.
    auto past_touch = [&](const Record& r) {
      if (r.state.rejected) return false;
      const double m = alpha_touch + beta_touch * r.state.theta;
      const double var_line = moment_std * moment_std / line_n;  // the intercept's
      const double var_f = r.state.residual_sigma * r.state.residual_sigma;
      const double var_pred = std::max(var_f - moment_std * moment_std, 0.0);
      const double sd = std::sqrt(var_line + var_pred);
      const double x = sign * (m - r.state.gamma_free) / sd;
      const double var_c = moment_std * moment_std + var_line;
      const double e_c = r.state.gamma - m, e_f = r.state.gamma - r.state.gamma_free;
      const double log_odds = LogNormalCdf(x) - LogNormalCdf(-x) +
                              0.5 * (e_f * e_f / var_f + std::log(var_f) -
                                     e_c * e_c / var_c - std::log(var_c));
      return log_odds > 0.0;
    };
    // Onset, also: the detector's hysteresis run backwards. Frames before the
    // onset whose residual already exceeds the release threshold belong to
    // the tap (a tap at the sweep's turnaround has no loading line: it is
    // detected only once the base turns back).
    // Out of the plane the residual is (r, r_y) with −r_y = q r on the tap's
    // wall: the push along (1, q)/√(1 + q²), q from the detected frames.
    double q_gg = 0, q_gm = 0;
    int q_n = 0;
    for (size_t j = begin; j < end; ++j) AddTilt(window_, j, &q_gg, &q_gm, &q_n);
    const OutOfPlane q_tap = loc.TiltFromMoments(q_gg, q_gm, q_n);
    const double q = q_tap.valid ? q_tap.q : 0.0;
    const double u = 1.0 / std::sqrt(1.0 + q * q);
    auto above_release = [&](const Record& r) {
      const double push =
          u * (sign * (r.state.gamma - r.state.gamma_free) - q * sign * r.state.moment_y);
      const double push_std =
          u * std::hypot(r.state.residual_sigma, q * r.state.moment_y_sigma);
      return push > cc.off_sigma * push_std;
    };
    while (first > 0 && begin - first < kBoundaryFrames &&
           ((touch_line && past_touch(window_[first - 1])) ||
            above_release(window_[first - 1])) &&
           pushes(window_[first - 1]))
      --first;
    // The push's dependence on the base's rate (the rod's damping, the drag
    // on the held rod) with the rate from the neighbouring frames' angles:
    // the causal filter's rate lags where the sweep turns, and a damped rod's
    // push is off by its damping times that lag (ζ 0.7 at 1 rad/s: 3 mN·m).
    // The interval (s) between frame i's neighbours when both they and the
    // frame are measurements, else 0 (no smoothed rate: the filter's stands).
    auto rate_interval = [&](size_t i) {
      if (i == 0 || i + 1 >= window_.size() || window_[i - 1].state.rejected ||
          window_[i + 1].state.rejected || window_[i].state.rejected)
        return 0.0;
      const double dt_s = 1e-9 * static_cast<double>(window_[i + 1].state.sample_time_ns -
                                                     window_[i - 1].state.sample_time_ns);
      return dt_s > 0.0 ? dt_s : 0.0;
    };
    auto rate_correction = [&](size_t i) {
      const double dt_s = rate_interval(i);
      if (dt_s == 0.0) return 0.0;
      const Record& r = window_[i];
      const double rate =
          std::remainder(window_[i + 1].state.theta - window_[i - 1].state.theta,
                         2.0 * M_PI) /
          dt_s;
      return r.state.wall_push_per_theta_dot * (rate - r.state.theta_dot);
    };
    // The detector's push (wall_push: the measured moment and the held rod's
    // dynamics) with the smoothed rate.
    auto measured_push = [&](size_t i) {
      return window_[i].state.wall_push + rate_correction(i);
    };
    // The variance the smoothed rate adds to the push: the encoder's
    // resolution on the two angles, over their interval, times ∂push/∂θ̇;
    // none where the filter's rate stands (its noise is in wall_push_std).
    auto rate_var = [&](size_t i) {
      const double dt_s = rate_interval(i);
      if (dt_s == 0.0) return 0.0;
      const double k = window_[i].state.wall_push_per_theta_dot / dt_s;
      return 2.0 * loc.theta_var() * k * k;
    };
    // The release frame by maximum likelihood over the candidates [lo, hi)
    // (ReleaseByLikelihood), push(i, &sd) the push that would hold frame i
    // and its σ.
    std::vector<double> cand_push, cand_sd;
    auto release_ml = [&](size_t lo, size_t hi, auto&& push) {
      if (hi <= lo) return;
      cand_push.clear();
      cand_sd.clear();
      for (size_t i = lo; i < hi; ++i) {
        double sd = 0.0;
        cand_push.push_back(push(i, &sd));
        cand_sd.push_back(sd);
      }
      last = lo + ReleaseByLikelihood(cand_push, cand_sd);
    };
    // Candidates from kBoundaryFrames before the detector's release.
    const size_t lo_release =
        std::max(first + 1, end >= kBoundaryFrames ? end - kBoundaryFrames : size_t{0});
    if (!unload.ok()) {
      // No unloading line (a tap of a few frames at the sweep's turnaround):
      // the detector's push with the smoothed rate, each frame's with its
      // own noise. The candidates run on over the following frames until one
      // whose push is clearly pulling (3 σ).
      //
      // With the old first-crossing rule (trim while push ≤ 0, extend while
      // push > off_sigma σ), a frame held with a push within off_sigma σ of
      // zero was free: at ζ 0.7 and 1 rad/s the damping moment 2ζcθ̇/ω_n
      // nearly cancels the stiffness at the release, and 32 of 63 taps ended
      // a frame early (pool_wall seed 1; recall 0.905 → 0.979).
      auto push = [&](size_t i, double* sd) {
        const double w = window_[i].state.wall_push_std;
        *sd = std::sqrt(w * w + rate_var(i));
        return measured_push(i);
      };
      if (base_velocity_known_) {
        size_t hi = end;
        double sd_hi = 0.0;
        while (hi < window_.size() && hi - end < kBoundaryFrames &&
               !window_[hi].state.rejected && pushes(window_[hi]) &&
               push(hi, &sd_hi) > -kHeldSigma * sd_hi)
          ++hi;
        release_ml(lo_release, hi, push);
      } else {
        // The base velocity unknown (SetBaseVelocityKnown): the first
        // crossing. The last frames the wall would hold only by pulling are
        // free; the following frames whose push stays above off_sigma of its
        // noise are in contact.
        while (last > first + 1 && end - last < kBoundaryFrames &&
               measured_push(last - 1) <= 0.0)
          --last;
        if (last == end)
          while (last < window_.size() && last - end < kBoundaryFrames &&
                 !window_[last].state.rejected &&
                 measured_push(last) > cc.off_sigma * window_[last].state.wall_push_std &&
                 pushes(window_[last]))
            ++last;
      }
    }
    if (unload.ok()) {
      // The detector ends a tap when the wall's push (the force that holds
      // the rod at the measured ψ with the tip still: stiffness, drag,
      // inertia, damping) falls below its noise. In contact the moment tracks
      // the motor angle along the unloading line; free, it does not. So: trim
      // the last frames that leave the line (the tip left the wall while the
      // push still read above the noise: a dynamic release); else extend over
      // the following frames that are on the line unless holding the rod on
      // it would take the wall pulling (the line averages the moment noise;
      // the wall only pushes).
      const double line_std =
          std::sqrt(std::max(unload.residual_var(), moment_std * moment_std));
      auto on_line = [&](const Record& r) {
        return !r.state.rejected && std::abs(r.state.gamma - unload.at(r.state.theta)) <=
                                        kLineSigma * line_std;
      };
      // Near the release the held tip does not move on a plane wall: the
      // chord keeps its angle in W, so the moment follows the contact's own
      // moment–angle relation, slope −3EI/a in the base's absolute angle
      // θ_abs = yaw + θ (SYSTEM.md §6), through the frames just before.
      // This line, not the one fitted over the whole unloading phase, gives
      // the moment the frame would hold: the fitted line's slope bends with
      // the deflection and with the filtered θ's lag where the servo speeds
      // up after a turnaround (1 rad/s: it put the release a frame late on
      // one tap in six). When the fitted slope departs from the contact's by
      // more than two standard errors and a tenth, the tip slides on a
      // curved wall (a pillar: the wall turns away under the tip, which
      // leaves it while the rod is still bent) and the fitted line stands.
      const double beta_release = -3.0 * loc.EI() / a;
      const double unload_scatter =
          std::max(unload.n * unload.residual_var() / std::max(unload.n - 2.0, 1.0),
                   moment_std * moment_std);
      const double unload_beta_se =
          std::sqrt(unload_scatter / (unload.n * unload.var_t()));
      const bool planar_release =
          std::abs(unload.beta() - beta_release) <=
          kReleaseSlopeSigma * unload_beta_se + kReleaseSlopeRel * std::abs(beta_release);
      auto theta_abs = [&](const Record& r) {
        return r.sample.theta1 + (r.has_pose ? r.pose.yaw() : 0.0);
      };
      auto release_line = [&](size_t i, double* value) {
        double sum = 0.0, n = 0.0;
        const double at = theta_abs(window_[i]);
        for (size_t j = i; j > first && n < kTouchLineFrames; --j) {
          const Record& q = window_[j - 1];
          if (q.state.rejected) continue;
          // Yaw on one side only (a pose gap): the angles do not compare.
          if (q.has_pose != window_[i].has_pose) return false;
          sum += q.state.gamma +
                 beta_release * std::remainder(at - theta_abs(q), 2.0 * M_PI);
          n += 1.0;
        }
        if (n < kTouchLineFrames) return false;
        *value = sum / n;
        return true;
      };
      while (last > first + 1 && end - last < kBoundaryFrames &&
             !on_line(window_[last - 1]))
        --last;
      // The release frame by maximum likelihood (ReleaseByLikelihood) among
      // the frames from kBoundaryFrames before the detector's release to the
      // last that follow it on the line (when none was trimmed): the push
      // that would hold frame i on the line, of σ² the line's (the mean of
      // kTouchLineFrames moments, or the fitted line's) plus the rate's.
      auto line_push = [&](size_t i, double* sd) {
        const Record& r = window_[i];
        // The fitted line's variance at θ: its mean's and its slope's
        // (leverage), σ² (1/n + (θ − θ̄)² / S_θθ); the candidates lie at the
        // end of the unloading phase, where the slope's term is the larger.
        double line = unload.at(r.state.theta);
        const double d_theta = r.state.theta - unload.st / unload.n;
        double var_line =
            unload_scatter *
            (1.0 / unload.n + d_theta * d_theta / (unload.n * unload.var_t()));
        if (planar_release && release_line(i, &line))
          var_line = moment_std * moment_std / kTouchLineFrames;
        *sd = std::sqrt(var_line + rate_var(i));
        return sign * line + measured_push(i) - sign * r.state.gamma;
      };
      if (base_velocity_known_) {
        size_t hi = last;
        if (last == end)
          while (hi < window_.size() && hi - end < kBoundaryFrames &&
                 on_line(window_[hi]) && pushes(window_[hi]))
            ++hi;
        release_ml(std::min(lo_release, last), hi, line_push);
      } else {
        // The base velocity unknown: the first crossing on the line. A last
        // frame that the wall could hold on the line only by pulling is free;
        // the following frames on the line that it holds by pushing are in
        // contact.
        double sd = 0.0;
        while (last > first + 1 && end - last < kBoundaryFrames &&
               !(line_push(last - 1, &sd) > 0.0))
          --last;
        if (last == end)
          while (last < window_.size() && last - end < kBoundaryFrames &&
                 on_line(window_[last]) && line_push(last, &sd) > 0.0 &&
                 pushes(window_[last]))
            ++last;
      }
    }
    while (last > first + 1 && !pushes(window_[last - 1])) --last;
    counts_.refined_frames +=
        static_cast<int64_t>(begin - first) +
        std::abs(static_cast<int64_t>(last) - static_cast<int64_t>(end));
    for (size_t i = last; i < end; ++i) window_[i].contact = false;
    if (static_cast<int>(last - first) < cc.min_tap_frames) return drop(first);
    if (cc.held_line_test) {
      // The touch: the first frame whose residual is above the release
      // threshold (the frames that the onset's backward test added before it
      // may be free: a held line drawn through them fits neither side).
      size_t touch = first;
      while (touch < last &&
             (window_[touch].state.rejected || !above_release(window_[touch])))
        ++touch;
      if (!HeldByTheWall(window_, loc, touch, last, a)) return drop(first);
    }
  }
  const int tap = next_tap_++;
  ++counts_.taps;
  if (shaft) ++counts_.shaft_taps;
  // Wall normal from the force summed over the tap.
  Eigen::Vector3d F_W = Eigen::Vector3d::Zero();
  int nf = 0;
  for (size_t i = first; i < last; ++i) {
    const Record& r = window_[i];
    if (!r.has_pose || r.state.rejected) continue;
    const Eigen::Matrix3d R_WA = r.pose.q_WB.toRotationMatrix() * RotZ(r.state.theta);
    // The zero was the mean of the first frames; a free rod bent then (drag
    // of the first sweep: Γ₀ ≈ 3 mN·m on calib_yaw) left (Fx, Fy) off by the
    // model's mean base force over them (ft_zero_force, ≈ (0, Γ₀ / L)) as the
    // moment by Γ₀ (b starts at −Γ₀): uncorrected, the force direction was
    // 10–13 mrad off the wall normal. The zero's drift since, b + Γ₀, moves
    // F_y by −(b + Γ₀) / L (the simulator's ft_bias_drift does).
    const double fy_drift_N =
        -(r.state.ft_bias + r.state.ft_zero_moment) / config_.rod.length_m;
    F_W += R_WA * Eigen::Vector3d(
                      r.sample.wrench_A[0] + r.state.ft_zero_force[0],
                      r.sample.wrench_A[1] + r.state.ft_zero_force[1] + fy_drift_N, 0.0);
    ++nf;
  }
  const double force_std = loc.force_std();
  // A shaft contact's distance from the moment and the lateral force: a point
  // load at a gives Γ = F⊥ a, so a is the least-squares slope of Γ on F⊥ over
  // the tap (one a per tap: the load point moves little within it), with its
  // variance σ_F² / ΣF⊥² · (1 + …) from the force noise.
  double a_var = 0.0;
  // F⊥ with the zero the moment has (as the normal's sum above): the free
  // rod's share of the decoder's zero and the drift since; a zero error δ
  // left in both Γ and F⊥ moves a by δ (1 − a/L) / F⊥, in Γ alone by δ / F⊥.
  const auto force_perp = [&](const Record& r) {
    return r.sample.wrench_A[1] + r.state.ft_zero_force[1] -
           (r.state.ft_bias + r.state.ft_zero_moment) / config_.rod.length_m;
  };
  if (shaft) {
    double sff = 0, sfg = 0;
    int nff = 0;
    for (size_t i = first; i < last; ++i) {
      const double f_perp = force_perp(window_[i]), g = window_[i].state.gamma;
      if (window_[i].state.rejected || g * f_perp <= 0) continue;
      sff += f_perp * f_perp;
      sfg += f_perp * g;
      ++nff;
    }
    if (nff >= 3 && sff > 25.0 * force_std * force_std) {
      a = std::clamp(sfg / sff, 0.05 * loc.length(), loc.length());
      a_var = a * a * force_std * force_std / sff;
      // The load point slides along the rod within a tap (on a round
      // obstacle): the spread of the per-frame Γ/F⊥, where the force is
      // clearly above its noise, bounds how far one a is off for a frame.
      double s1 = 0, s2 = 0;
      int ns = 0;
      for (size_t i = first; i < last; ++i) {
        const double f_perp = force_perp(window_[i]), g = window_[i].state.gamma;
        if (window_[i].state.rejected || g * f_perp <= 0 ||
            std::abs(f_perp) < 10.0 * force_std)
          continue;
        const double ai = g / f_perp;
        s1 += ai;
        s2 += ai * ai;
        ++ns;
      }
      if (ns >= 3) a_var = std::max(a_var, s2 / ns - (s1 / ns) * (s1 / ns));
    }
  }
  // Out of the sweep plane: q = n_z / n_y from −My against Γ. One q for the
  // tap, and the frames' local estimates (within kTiltHalfWindow) pulled
  // towards it by how much the local estimates spread beyond their noise
  // (the tilt changes along a rough wall; on a plane they spread by noise
  // alone and the tap's q stands).
  double s_gg = 0, s_gm = 0;
  int n_tilt = 0;
  for (size_t j = first; j < last; ++j) AddTilt(window_, j, &s_gg, &s_gm, &n_tilt);
  OutOfPlane tap_tilt = loc.TiltFromMoments(s_gg, s_gm, n_tilt);
  // A tilted wall (q ~ N(0, 1), TiltFromMoments' prior) against a vertical
  // one (q = 0): the Bayes factor of the moments exceeds 1 when
  // q² / var > ln((1 + var) / var) (≈ 3σ for a tap); otherwise the wall is
  // taken as vertical, with the estimate's variance kept in the covariance.
  if (tap_tilt.valid &&
      tap_tilt.q * tap_tilt.q <= std::log1p(1.0 / tap_tilt.q_var) * tap_tilt.q_var)
    tap_tilt.q = 0.0;
  double spread = 0.0;
  int n_spread = 0;
  for (size_t i = first; i < last; ++i) {
    if (window_[i].state.rejected) continue;
    const OutOfPlane w = LocalTilt(window_, loc, i, first, last);
    spread += (w.q - tap_tilt.q) * (w.q - tap_tilt.q) - w.q_var;
    ++n_spread;
  }
  // The local estimates count when their departures from the tap's q, each
  // with the prior N(0, 1), beat the tap's q alone by the same Bayes factor
  // over B disjoint blocks of 2 kTiltHalfWindow + 1 frames:
  // Σ (q_b − q_tap)² / var_b > Σ ln((1 + var_b) / var_b).
  double chi2_blocks = 0.0, penalty = 0.0;
  int blocks = 0;
  for (size_t b0 = first; b0 < last; b0 += 2 * kTiltHalfWindow + 1) {
    double b_gg = 0, b_gm = 0;
    int b_n = 0;
    const size_t b1 = std::min(last, b0 + 2 * kTiltHalfWindow + 1);
    for (size_t j = b0; j < b1; ++j) AddTilt(window_, j, &b_gg, &b_gm, &b_n);
    const OutOfPlane b = loc.TiltFromMoments(b_gg, b_gm, b_n);
    if (!b.valid) continue;
    chi2_blocks += (b.q - tap_tilt.q) * (b.q - tap_tilt.q) / b.q_var;
    penalty += std::log1p(1.0 / b.q_var);
    ++blocks;
  }
  const bool local_tilt = blocks > 1 && chi2_blocks > penalty;
  const double tilt_spread_var =
      local_tilt && n_spread > 0 ? std::max(0.0, spread / n_spread) : 0.0;
  for (size_t i = first; i < last; ++i) {
    Record& r = window_[i];
    r.contact = !r.state.rejected;
    if (!r.has_pose || !r.contact) continue;
    Eigen::Vector2d n_A;
    const double normal_var = loc.NormalFromForce(
        F_W, nf, r.pose.q_WB.toRotationMatrix() * RotZ(r.state.theta), &n_A);
    const double psi = loc.DeflectionFromMoment(r.state.gamma);
    ContactPoint p =
        loc.Localise(r.state.theta, psi, n_A, normal_var, r.pose, a, a_var,
                     FrameTilt(window_, loc, i, first, last, tap_tilt, tilt_spread_var));
    p.stamp_ns = r.sample.stamp_ns;
    p.tap = tap;
    if (r.pose.bridged_gap) p.flags |= kPoseInterpolated;
    r.state.point = p;
    if (shaft) {
      // The rod beyond a shaft contact bends around the obstacle: only the
      // part up to the contact is known to have passed through water.
      r.state.rod.p_WT = p.p_WC;
      r.state.rod.p_W_mid = 0.5 * (r.state.rod.p_WA + p.p_WC);
    }
  }
  Emit(last);
}

void LogLocaliser::Emit(size_t count) {
  count = std::min(count, window_.size());
  for (size_t k = 0; k < count; ++k) {
    Record& r = window_.front();
    FrameResult f;
    f.stamp_ns = r.sample.stamp_ns;
    f.sample_time_ns = estimator_.SampleTime(r.sample.stamp_ns);
    f.pose_valid = r.has_pose;
    f.pose = r.pose;
    f.in_contact = r.contact;
    f.rod = r.state.rod;
    f.rod.in_contact = r.contact;
    if (r.contact && r.has_pose) f.point = r.state.point;
    f.theta = r.state.theta;
    f.theta_dot = r.state.theta_dot;
    f.gamma = r.state.gamma;
    f.gamma_free = r.state.gamma_free;
    f.residual_sigma = r.state.residual_sigma;
    f.ft_bias = r.state.ft_bias;
    f.ft_bias_rate = r.state.ft_bias_rate;
    f.ft_bias_cov = r.state.ft_bias_cov;
    f.rov_speed_m_s = r.has_pose ? r.pose.v_WB.norm() : 0.0;
    ++counts_.frames;
    if (f.in_contact) ++counts_.contact_frames;
    if (on_frame_) on_frame_(f);
    window_.pop_front();
  }
  // Indices into window_ shift by count.
  if (tap_open_) {
    tap_begin_ = tap_begin_ >= count ? tap_begin_ - count : 0;
    tap_end_ = tap_end_ >= count ? tap_end_ - count : 0;
  }
}

}  // namespace feeler::contact
