#include "feeler/diagnosis/replay.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>

#include "feeler/common/check.h"
#include "feeler/common/error.h"
#include "feeler/common/so3.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/model/free_rod_zero.h"
#include "feeler/model/modal.h"
#include "feeler/model/motor.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sensors/encoder.h"

namespace feeler::diagnosis {
namespace {

constexpr double kTwoPi = 6.283185307179586;
constexpr double kMotorDt = 1e-3;  // The simulator's and the servo model's step (s).

// The servo replayed on a 1 ms grid from the first command.
struct MotorTrace {
  double t0 = 0.0;
  std::vector<double> theta, theta_dot, theta_ddot, reference;
  // The antenna base after the gear's dead band (motor_backlash; θ
  // without it): what drives the rod, while the encoder reads θ.
  std::vector<double> out, out_dot, out_ddot;
  std::vector<double> bend;  // Local |Δ²θ*| of the commands (rad).

  bool Has(double t) const { return t >= t0 && t <= t0 + (theta.size() - 1) * kMotorDt; }
  static double Lerp(const std::vector<double>& v, double f) {
    const size_t n = v.size();
    const double x = std::clamp(f, 0.0, static_cast<double>(n - 1));
    const size_t i = std::min(static_cast<size_t>(x), n - 2);
    const double a = x - i;
    return v[i] + a * (v[i + 1] - v[i]);
  }
  double Theta(double t) const { return Lerp(theta, (t - t0) / kMotorDt); }
  double ThetaDot(double t) const { return Lerp(theta_dot, (t - t0) / kMotorDt); }
  double ThetaDdot(double t) const { return Lerp(theta_ddot, (t - t0) / kMotorDt); }
  double Out(double t) const { return Lerp(out, (t - t0) / kMotorDt); }
  double OutDot(double t) const { return Lerp(out_dot, (t - t0) / kMotorDt); }
  double OutDdot(double t) const { return Lerp(out_ddot, (t - t0) / kMotorDt); }
  double Reference(double t) const { return Lerp(reference, (t - t0) / kMotorDt); }
  double Bend(double t) const { return Lerp(bend, (t - t0) / kMotorDt); }
};

// A held command's level reaches the servo at an instant the log does not
// stamp: the command stream records the level at its own rate (a level that
// changed since the previous command is stamped at the next one), and a real
// servo takes a command after the bus's latency and within its own control
// period. So the instant of each level change is only known to lie within the
// command period up to its stamp. The encoder reads the servo's response to
// it (before the gear's play, so no rod effect moves it): each change's
// instant is fitted to the encoder frames over `kStepFitWindow_s` after it,
// one change at a time in order (the servo's state at the earliest candidate
// instant depends only on the earlier changes).
constexpr double kStepFitWindow_s = 0.04;
constexpr int kStepFitCandidates = 21;  // over the command period

// The commanded level over the servo step (lo, hi]: the mean of the held
// levels weighted by their time in it; level k holds from apply[k].
double HeldLevel(const std::vector<double>& apply, const std::vector<double>& ref,
                 double lo, double hi, size_t* cursor) {
  size_t k = *cursor;
  while (k + 1 < apply.size() && apply[k + 1] <= lo) ++k;
  *cursor = k;
  double sum = 0.0, at = lo;
  size_t i = k;
  while (i + 1 < apply.size() && apply[i + 1] < hi) {
    const double next = std::max(at, apply[i + 1]);
    sum += ref[i] * (next - at);
    at = next;
    ++i;
  }
  sum += ref[i] * (hi - at);
  return sum / (hi - lo);
}

MotorTrace ReplayMotor(const LogData& data, const config::SystemConfig& cfg,
                       const std::string& hold_mode, double t_end,
                       const std::vector<double>& enc_t,
                       const std::vector<double>& enc_theta, bool fit_step_instants,
                       int* steps_fitted) {
  MotorTrace m;
  const std::vector<io::MotorCmdRow>& cmd = data.commands;
  std::vector<double> t(cmd.size()), ref(cmd.size());
  int repeats = 0;
  for (size_t i = 0; i < cmd.size(); ++i) {
    t[i] = cmd[i].stamp_ns * 1e-9;
    ref[i] = sensors::TicksToAngle(cmd[i].ticks1, cfg.motor.zero_ticks,
                                   cfg.motor.ticks_per_rev);
    if (i > 0 && cmd[i].ticks1 == cmd[i - 1].ticks1) ++repeats;
  }
  const bool hold = hold_mode == "hold" ||
                    (hold_mode == "auto" && repeats > static_cast<int>(cmd.size()) / 2);
  const bool cubic = hold_mode != "linear";
  m.t0 = t.front();
  const size_t n =
      static_cast<size_t>(std::max(2.0, std::ceil((t_end - m.t0) / kMotorDt) + 2.0));
  m.theta.resize(n);
  m.theta_dot.resize(n);
  m.theta_ddot.resize(n);
  m.out.resize(n);
  m.reference.resize(n);
  m.bend.resize(n);
  model::MotorModel motor(cfg.motor, cfg.model, kMotorDt);
  motor.Reset(ref.front() * cfg.motor.steady_state_ratio);
  if (hold && fit_step_instants && !enc_t.empty()) {
    // apply[k]: the instant from which ref[k] drives the servo; as stamped,
    // the servo step that ends at t[k] is the first with it.
    std::vector<double> apply(t.size());
    for (size_t i = 0; i < t.size(); ++i) apply[i] = t[i] - kMotorDt;
    apply.front() = -std::numeric_limits<double>::infinity();
    model::MotorModel run = motor;
    size_t j_run = 0, cursor = 0;
    auto advance = [&](model::MotorModel* mm, size_t* j, size_t j_to, size_t* cur) {
      for (; *j < j_to && *j < n; ++*j) {
        const double lo = m.t0 + *j * kMotorDt;
        mm->Step(HeldLevel(apply, ref, lo, lo + kMotorDt, cur));
      }
    };
    int fitted = 0;
    for (size_t k = 1; k < t.size(); ++k) {
      if (cmd[k].ticks1 == cmd[k - 1].ticks1) continue;
      const double period = t[k] - t[k - 1];
      if (!(period > 0)) continue;
      const double earliest = apply[k] - period;
      // The next change's earliest instant bounds the frames this one explains.
      size_t k_next = k + 1;
      while (k_next < t.size() && cmd[k_next].ticks1 == cmd[k_next - 1].ticks1) ++k_next;
      double t_stop = t[k] + kStepFitWindow_s;
      if (k_next < t.size())
        t_stop = std::min(t_stop, apply[k_next] - (t[k_next] - t[k_next - 1]));
      const auto first = std::upper_bound(enc_t.begin(), enc_t.end(), earliest);
      const auto last = std::upper_bound(enc_t.begin(), enc_t.end(), t_stop);
      if (first >= last) continue;
      const size_t j_from = static_cast<size_t>(std::clamp(
          std::floor((earliest - m.t0) / kMotorDt), 0.0, static_cast<double>(n)));
      advance(&run, &j_run, j_from, &cursor);
      const size_t j_to =
          std::min(n, static_cast<size_t>(std::ceil((t_stop - m.t0) / kMotorDt)) + 2);
      if (j_to < j_from + 2) continue;
      std::vector<double> cost(kStepFitCandidates);
      std::vector<double> th(j_to - j_from + 1);
      for (int c = 0; c < kStepFitCandidates; ++c) {
        apply[k] = t[k] - kMotorDt - period * c / (kStepFitCandidates - 1);
        model::MotorModel mm = run;
        size_t j = j_from, cur = cursor;
        th[0] = mm.theta();
        while (j < j_to) {
          advance(&mm, &j, j + 1, &cur);
          th[j - j_from] = mm.theta();
        }
        double sse = 0.0;
        for (auto it = first; it != last; ++it) {
          const double x = std::clamp((*it - m.t0) / kMotorDt - j_from, 0.0,
                                      static_cast<double>(th.size() - 1));
          const size_t i0 = std::min(static_cast<size_t>(x), th.size() - 2);
          const double pred = th[i0] + (x - i0) * (th[i0 + 1] - th[i0]);
          const double r = sensors::WrapAngle(enc_theta[it - enc_t.begin()] - pred);
          sse += r * r;
        }
        cost[c] = sse;
      }
      int best = 0;
      for (int c = 1; c < kStepFitCandidates; ++c)
        if (cost[c] < cost[best]) best = c;
      double shift = best;
      if (best > 0 && best + 1 < kStepFitCandidates) {  // parabola through the three
        const double den = cost[best - 1] - 2 * cost[best] + cost[best + 1];
        if (den > 0) shift += 0.5 * (cost[best - 1] - cost[best + 1]) / den;
      }
      apply[k] = t[k] - kMotorDt - period * shift / (kStepFitCandidates - 1);
      ++fitted;
    }
    if (steps_fitted) *steps_fitted = fitted;
    size_t cur = 0;
    for (size_t j = 0; j < n; ++j) {
      const double lo = m.t0 + j * kMotorDt;
      m.reference[j] = HeldLevel(apply, ref, lo, lo + kMotorDt, &cur);
      m.bend[j] = 0.0;
      m.theta[j] = motor.theta();
      m.out[j] = motor.output_angle();
      motor.Step(m.reference[j]);
    }
  }
  size_t k = 0;
  for (size_t j = 0; j < n && !(hold && fit_step_instants && !enc_t.empty()); ++j) {
    // The step from t_j to t_j+1 takes the reference at its end, as the
    // simulator's servo does.
    const double tj = m.t0 + (j + 1) * kMotorDt;
    while (k + 1 < t.size() && t[k + 1] <= tj) ++k;
    double r = ref[k];
    double bend = 0.0;  // |second difference| of the commands around t_j
    if (!hold && k + 1 < t.size()) {
      const double a =
          std::clamp((tj - t[k]) / std::max(1e-9, t[k + 1] - t[k]), 0.0, 1.0);
      const double p1 = ref[k], p2 = p1 + sensors::WrapAngle(ref[k + 1] - ref[k]);
      if (cubic && k >= 1 && k + 2 < t.size()) {
        // Catmull–Rom through the four commands around t_j.
        const double p0 = p1 - sensors::WrapAngle(ref[k] - ref[k - 1]);
        const double p3 = p2 + sensors::WrapAngle(ref[k + 2] - ref[k + 1]);
        r = 0.5 * (2 * p1 + (-p0 + p2) * a + (2 * p0 - 5 * p1 + 4 * p2 - p3) * a * a +
                   (-p0 + 3 * p1 - 3 * p2 + p3) * a * a * a);
        bend = std::max(std::abs(p2 - 2 * p1 + p0), std::abs(p3 - 2 * p2 + p1));
      } else {
        r = p1 + a * (p2 - p1);
      }
    }
    m.reference[j] = r;
    m.bend[j] = bend;
    m.theta[j] = motor.theta();
    m.out[j] = motor.output_angle();
    motor.Step(r);
  }
  // Rates by differences of θ on the grid, as the simulator takes them:
  // MotorModel::theta_ddot() leaves out the zero's b1·u̇ term, which a ramp
  // (a sweep) makes −b1 · gain · θ̇* (≈ −4 rad/s² at 0.5 rad/s).
  auto rates = [n](const std::vector<double>& x, std::vector<double>* d) {
    d->resize(n);
    for (size_t j = 0; j < n; ++j) {
      const size_t a = j > 0 ? j - 1 : 0, b = std::min(n - 1, j + 1);
      (*d)[j] = (x[b] - x[a]) / ((b - a) * kMotorDt);
    }
  };
  rates(m.theta, &m.theta_dot);
  rates(m.theta_dot, &m.theta_ddot);
  rates(m.out, &m.out_dot);
  rates(m.out_dot, &m.out_ddot);
  return m;
}

// The fused surface, locally: in the sweep plane (the contact model is
// planar, SYSTEM.md §7; walls are vertical), a line through the mean
// contacts of the other taps within the radius and at the same height
// (±2 cm); the residual is the point's distance to it along the line's
// normal. Only points with neighbour taps on both sides along the line are
// used.
//
// The wall is sampled once a tap, often 0.2–0.3 m apart, and it need not be
// flat: a corrugated sheet pile bends by centimetres between two taps, which
// no fit through the taps' positions can see. Each tap's own contacts trace
// a short stretch of the wall and give its tangent there; a point is scored
// only where the neighbour taps' tangents agree with the line between them
// (within 3 σ of their own spread): there the wall is straight to within the
// measurement and the line is the surface. Elsewhere the surface between the
// taps is not resolved and the point carries no evidence.
struct TapShape {
  int tap = -1;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  Eigen::Vector2d tangent = Eigen::Vector2d::Zero();
  double angle_var = -1.0;  ///< Variance of the tangent's angle; < 0: unknown.
  double normal_var = 0.0;  ///< Mean variance of its points along the normal.
};

std::vector<TapShape> TapShapes(const std::vector<contact::FrameResult>& frames,
                                const std::vector<size_t>& contact_idx) {
  constexpr double kMinSpan_m = 0.005;
  std::vector<TapShape> shapes;
  std::vector<std::vector<Eigen::Vector2d>> points;
  std::vector<std::vector<double>> vars;
  for (size_t i : contact_idx) {
    const contact::ContactPoint& p = frames[i].point;
    size_t k = 0;
    while (k < shapes.size() && shapes[k].tap != p.tap) ++k;
    if (k == shapes.size()) {
      shapes.push_back(TapShape());
      shapes.back().tap = p.tap;
      points.emplace_back();
      vars.emplace_back();
    }
    points[k].push_back(p.p_WC.head<2>());
    vars[k].push_back(p.cov_W.topLeftCorner<2, 2>().trace() / 2.0);
  }
  for (size_t k = 0; k < shapes.size(); ++k) {
    const std::vector<Eigen::Vector2d>& q = points[k];
    TapShape& t = shapes[k];
    for (const Eigen::Vector2d& x : q) t.mean += x;
    t.mean /= q.size();
    Eigen::Matrix2d S = Eigen::Matrix2d::Zero();
    for (const Eigen::Vector2d& x : q) S += (x - t.mean) * (x - t.mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(S);
    t.tangent = es.eigenvectors().col(1);
    double v = 0.0;
    for (double x : vars[k]) v += x;
    t.normal_var = v / vars[k].size();
    const double suu = es.eigenvalues()[1];
    if (q.size() < 4 || !(suu > kMinSpan_m * kMinSpan_m)) continue;
    // Spread about the tap's own line: at least the points' covariance.
    const double s2 = std::max(t.normal_var, es.eigenvalues()[0] / (q.size() - 2));
    t.angle_var = s2 / suu;
  }
  return shapes;
}

void SurfaceResiduals(const std::vector<contact::FrameResult>& frames,
                      const std::vector<size_t>& contact_idx, const ReplayOptions& o,
                      std::vector<double>* residual, std::vector<double>* sigma,
                      std::vector<bool>* valid, std::vector<Eigen::Vector2d>* line_normal,
                      std::vector<double>* line_angle_var) {
  constexpr double kSameHeight_m = 0.02;
  constexpr double kStraight_sigma = 3.0;
  const size_t n = contact_idx.size();
  residual->assign(n, 0.0);
  sigma->assign(n, 1.0);
  valid->assign(n, false);
  line_normal->assign(n, Eigen::Vector2d::Zero());
  line_angle_var->assign(n, 0.0);
  const double r2 = o.surface_radius_m * o.surface_radius_m;
  const std::vector<TapShape> shapes = TapShapes(frames, contact_idx);
  std::vector<const TapShape*> nb;
  for (size_t a = 0; a < n; ++a) {
    const contact::ContactPoint& pa = frames[contact_idx[a]].point;
    nb.clear();
    int frames_near = 0;
    for (const TapShape& t : shapes) {
      if (t.tap == pa.tap) continue;
      const Eigen::Vector2d d = t.mean - pa.p_WC.head<2>();
      if (d.squaredNorm() > r2) continue;
      // Same height: the tap's first frame stands for it.
      bool same = false;
      for (size_t b = 0; b < n && !same; ++b) {
        const contact::ContactPoint& pb = frames[contact_idx[b]].point;
        if (pb.tap != t.tap) continue;
        same = std::abs(pb.p_WC.z() - pa.p_WC.z()) < kSameHeight_m;
        break;
      }
      if (!same) continue;
      nb.push_back(&t);
      for (size_t b = 0; b < n; ++b)
        frames_near += frames[contact_idx[b]].point.tap == t.tap;
    }
    if (nb.size() < 2 || frames_near < o.min_neighbours) continue;
    // The line through the neighbour taps' means (weighted by their normal
    // variance), in the frame of their principal direction.
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const TapShape* t : nb) mean += t->mean;
    mean /= nb.size();
    Eigen::Matrix2d S = Eigen::Matrix2d::Zero();
    for (const TapShape* t : nb) S += (t->mean - mean) * (t->mean - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(S);
    if (!(es.eigenvalues()[1] > 4.0 * es.eigenvalues()[0])) continue;
    const Eigen::Vector2d normal = es.eigenvectors().col(0);
    const Eigen::Vector2d along = es.eigenvectors().col(1);
    double lo = 0.0, hi = 0.0, sw = 0.0, swu = 0.0, swuu = 0.0, sww = 0.0, swuw = 0.0;
    bool straight = true;
    for (const TapShape* t : nb) {
      const Eigen::Vector2d d = t->mean - pa.p_WC.head<2>();
      const double u = along.dot(d), w = normal.dot(d);
      lo = std::min(lo, u);
      hi = std::max(hi, u);
      const double wt = 1.0 / std::max(1e-14, t->normal_var);
      sw += wt;
      swu += wt * u;
      swuu += wt * u * u;
      sww += wt * w;
      swuw += wt * u * w;
      // The tap's own tangent against the line (angle, sign-free).
      if (t->angle_var < 0) {
        straight = false;
        continue;
      }
      const double sin_angle = std::abs(normal.dot(t->tangent));
      if (sin_angle * sin_angle > kStraight_sigma * kStraight_sigma * t->angle_var)
        straight = false;
    }
    if (!(lo < 0.0 && hi > 0.0) || !straight) continue;
    // Weighted line w = c0 + c1 u; the point sits at u = 0, w = 0.
    const double det = sw * swuu - swu * swu;
    if (!(det > 0)) continue;
    const double c0 = (swuu * sww - swu * swuw) / det;
    const double var_fit = swuu / det;
    const double var_point = normal.dot(pa.cov_W.topLeftCorner<2, 2>() * normal);
    (*residual)[a] = -c0;
    (*sigma)[a] = std::sqrt(std::max(1e-14, var_point + var_fit));
    (*valid)[a] = true;
    // The line's own direction (slope c1 in the principal frame) and the
    // variance of its angle, for the contact-force channel.
    const double c1 = (sw * swuw - swu * sww) / det;
    (*line_normal)[a] = (normal - c1 * along).normalized();
    (*line_angle_var)[a] = sw / det / (1.0 + c1 * c1) / (1.0 + c1 * c1);
  }
}

// The contact-force channel (replay.h, kContactForce): per tip contact frame
// with a fused line, the angle of the measured (Fx, Fy) from the line's
// normal against the lean that Coulomb friction gives a slipping tip. The
// simulator's friction (sim/rod_contact.cc) anchors the tip and lets it slip
// once |F_t| > μ F_n; on pool_wall and corner (20 s, seeds 1-3, μ 0.3) the
// tip slips on every frame (its speed along the wall 0.065-0.07 m/s median,
// the ROV passing along the wall) and F_t / F_n = −μ sign v_s (mean
// −0.295 to −0.306, against ±0.08 of noise per frame).
void ContactForceRows(
    const std::vector<contact::FrameResult>& loc,
    const std::vector<sensors::HapticSample>& frames, const std::vector<double>& t_frame,
    const std::vector<size_t>& contact_idx, const std::vector<ResidualRow>& contact_rows,
    const std::vector<bool>& valid, const std::vector<Eigen::Vector2d>& line_normal,
    const std::vector<double>& line_angle_var, const config::SystemConfig& cfg, double mu,
    const Eigen::Vector2d& zero_force, const ReplayOptions& o,
    std::vector<ResidualRow>* rows, std::vector<ReplayResult::ForceRow>* force_rows) {
  // Floors for a configuration without noise (every σ set to 0): the slip's
  // standard error and the angle's σ would be 0, the slip's sign 0/0 and z
  // infinite. 1 µm/s and 1 µrad are far below any real sensor's (FT 5 mN at
  // 0.3 N: 17 mrad; the tip points' 1 mm over 0.2 s: 5 mm/s).
  constexpr double kMinSlipStd_m_s = 1e-6;
  constexpr double kMinAngleStd_rad = 1e-6;
  const double sx = cfg.sensors.ft.noise_std[0], sy = cfg.sensors.ft.noise_std[1];
  const double yaw_var =
      cfg.sensors.mocap.noise_std_rad * cfg.sensors.mocap.noise_std_rad;
  const double min_force = o.force_min_sigmas * std::max(sx, sy);
  const size_t n = contact_idx.size();
  for (size_t a = 0; a < n; ++a) {
    if (!valid[a]) continue;
    const size_t i = contact_idx[a];
    const contact::FrameResult& r = loc[i];
    if (r.point.flags & contact::kShaftContact) continue;
    // The line's normal in W, towards the rod's base (the side the wall
    // pushes from), and its tangent (+90° about z).
    Eigen::Vector2d n_W = line_normal[a];
    if (n_W.dot((r.rod.p_WA - r.point.p_WC).head<2>()) < 0) n_W = -n_W;
    const Eigen::Vector2d t_W(-n_W.y(), n_W.x());
    // Into A: R_WA = R_WB Rz(θ); the planar part.
    const Eigen::Matrix3d R_WA =
        r.pose.q_WB.toRotationMatrix() *
        Eigen::AngleAxisd(r.theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const Eigen::Vector3d n3 = R_WA.transpose() * Eigen::Vector3d(n_W.x(), n_W.y(), 0.0);
    if (!(n3.head<2>().norm() > 0.5)) continue;
    const Eigen::Vector2d n_A = n3.head<2>().normalized();
    const Eigen::Vector2d t_A(-n_A.y(), n_A.x());
    // The measured force with the zero's share of the free rod's force back.
    const Eigen::Vector2d F =
        Eigen::Vector2d(frames[i].wrench_A[0], frames[i].wrench_A[1]) + zero_force;
    const double Fn = F.dot(n_A), Ft = F.dot(t_A), F2 = F.squaredNorm();
    if (!(Fn > min_force) || !(F2 > 0.0)) continue;
    // The tip's slip velocity along the wall: the slope of its tap's tip
    // points (along t_W) against time within ±slip_window_s, and its
    // standard error from the points' covariance along t_W. A tap's frames
    // are consecutive in contact_idx (frame order, so in time order): the
    // scan walks out from a to the window's ends, not over the whole tap.
    // Shaft-flagged frames are not the tip's points and are left out.
    double sw = 0.0, st = 0.0, stt = 0.0, su = 0.0, stu = 0.0, var_u = 0.0;
    const Eigen::Vector3d t3(t_W.x(), t_W.y(), 0.0);
    auto add = [&](size_t b) {
      const size_t j = contact_idx[b];
      if (loc[j].point.flags & contact::kShaftContact) return;
      const double dt = t_frame[j] - t_frame[i];
      const double u = t_W.dot((loc[j].point.p_WT - r.point.p_WT).head<2>());
      var_u += t3.dot(loc[j].point.cov_W * t3);
      sw += 1.0;
      st += dt;
      stt += dt * dt;
      su += u;
      stu += dt * u;
    };
    auto in_window = [&](size_t b) {
      const size_t j = contact_idx[b];
      return loc[j].point.tap == r.point.tap &&
             std::abs(t_frame[j] - t_frame[i]) <= o.slip_window_s;
    };
    for (size_t b = a; b > 0 && in_window(b - 1); --b) add(b - 1);
    for (size_t b = a; b < n && in_window(b); ++b) add(b);
    const double det = sw * stt - st * st;
    if (sw < 3 || !(det > 0)) continue;
    const double v = (sw * stu - st * su) / det;
    const double var_v =
        std::max(var_u / sw * sw / det, kMinSlipStd_m_s * kMinSlipStd_m_s);
    const double s = v / std::sqrt(v * v + var_v);
    const double alpha = std::atan2(Ft, Fn);
    const double alpha_pred = -std::atan(mu * s);
    // The FT's noise across the force, over |F|.
    const double cross2 = (sx * sx * F.y() * F.y() + sy * sy * F.x() * F.x()) / F2;
    // Not in σ: the rod's own drag, inertia and added mass in contact (the
    // simulator holds the tip quasi-statically: its force is along the
    // wall's normal whatever the base does, docs/diagnosis.md).
    const double var = std::max(cross2 / F2 + line_angle_var[a] + yaw_var,
                                kMinAngleStd_rad * kMinAngleStd_rad);
    ResidualRow row = contact_rows[a];
    row.z = (alpha - alpha_pred) / std::sqrt(var);
    rows->push_back(row);
    force_rows->push_back({alpha, s, std::sqrt(var)});
  }
}

// ------------------------------------------------------- gyro-aided poses

// The body's pose at a frame's instant from the motion capture with the gyro
// between its samples. The localiser's PoseBuffer fits a quadratic to the
// mocap attitude over ±contact.pose_half_window_s; a yaw step of the ROV
// (its rate from 0 to ≈ 0.9 rad/s within two IMU samples) is a kink in the
// yaw that no quadratic over 0.3 s follows: at the kink the fit is off by
// ≈ 0.09 Δω h (12 mrad at 0.9 rad/s, h = 0.15 s), which the rod's 0.6 m
// lever turns into millimetres at the contact point, against a covariance
// that holds the fit's noise only. The gyro follows the kink: the attitude
// is R_WB(t) = D(t) G(t), with G the gyro's body rates integrated
// (trapezoids, the rate linear between samples) and D = R_WB G⁻¹ slowly
// varying (the gyro's bias and noise only), fitted by the same PoseBuffer
// (same window, noise and outlier gate) to D_i = R_WM,i G(t_i)⁻¹ at the
// mocap samples' true instants. The position is the marker's moved through
// the lever arm sample by sample and fitted as before.
class GyroAidedPoses {
 public:
  /// A stretch of [t_begin, t_end] (true instants, ns) without the gyro: an
  /// IMU step longer than kMaxGyroGap_ns, or before the first or after the
  /// last usable sample.
  struct Gap {
    int64_t start_ns = 0, end_ns = 0;
  };
  // [t_begin_ns, t_end_ns]: the span the poses are asked for (the frames').
  GyroAidedPoses(const LogData& data, const config::SystemConfig& cfg, int64_t t_begin_ns,
                 int64_t t_end_ns) {
    // One gyro integral per gap-free segment of the IMU stream.
    std::vector<Segment> segs(1);
    for (const io::ImuRow& r : data.imu) {
      if (!r.w_B.allFinite()) continue;
      Segment* s = &segs.back();
      if (!s->t.empty() && r.stamp_ns <= s->t.back()) continue;
      if (!s->t.empty() && r.stamp_ns - s->t.back() > kMaxGyroGap_ns) {  // a dropout
        segs.emplace_back();
        s = &segs.back();
      }
      if (s->t.empty()) {
        s->g.push_back(Eigen::Quaterniond::Identity());
      } else {
        const double dt = (r.stamp_ns - s->t.back()) * 1e-9;
        s->g.push_back((s->g.back() * Eigen::Quaterniond(common::so3::Exp<double>(
                                          0.5 * dt * (s->w.back() + r.w_B))))
                           .normalized());
      }
      s->t.push_back(r.stamp_ns);
      s->w.push_back(r.w_B);
    }
    contact::PoseBuffer::Options bo = contact::PoseBuffer::Options::FromConfig(cfg);
    const int64_t latency_ns =
        static_cast<int64_t>(std::llround(cfg.sensors.mocap.latency_s * 1e9));
    const Eigen::Vector3d p_BM = cfg.sensors.mocap.p_BM_m;
    for (Segment& s : segs) {
      if (s.t.size() < 2) continue;  // a lone sample integrates nothing
      contact::PoseBuffer::Options so = bo;
      so.latency_s = 0.0;
      so.p_BM.setZero();
      so.capacity = static_cast<int>(data.mocap.size()) + 8;
      s.buffer = std::make_unique<contact::PoseBuffer>(so);
      for (const io::MocapRow& r : data.mocap) {
        const int64_t t = r.stamp_ns - latency_ns;
        Eigen::Quaterniond g;
        Eigen::Vector3d w;
        if (!s.Gyro(t, &g, &w)) continue;
        // X_WB = X_WM X_BM⁻¹ (X_BM: the translation p_BM).
        const Eigen::Quaterniond q = r.q_WM.normalized();
        s.buffer->Push(t, r.p_WM - (q * p_BM), q * g.conjugate());
      }
      if (s.buffer->size() >= 2) segments_.push_back(std::move(s));
    }
    if (segments_.empty()) return;
    // Between the segments and at the ends: the localiser's own smoother of
    // the motion capture as it is (latency and lever arm its own).
    bo.capacity = static_cast<int>(data.mocap.size()) + 8;
    plain_ = std::make_unique<contact::PoseBuffer>(bo);
    for (const io::MocapRow& r : data.mocap) plain_->Push(r.stamp_ns, r.p_WM, r.q_WM);
    int64_t prev = t_begin_ns;
    for (const Segment& s : segments_) {
      if (s.t.front() - prev > kMaxGyroGap_ns) gaps_.push_back({prev, s.t.front()});
      prev = s.t.back();
    }
    if (t_end_ns - prev > kMaxGyroGap_ns) gaps_.push_back({prev, t_end_ns});
  }
  bool ok() const { return !segments_.empty(); }
  const std::vector<Gap>& gaps() const { return gaps_; }

  /// The pose at t; *aided: from a gyro segment (false: the plain smoother).
  bool Query(int64_t t_ns, contact::PoseEstimate* pose, bool* aided) const {
    *aided = false;
    if (!ok()) return false;
    const Segment* s = SegmentAt(t_ns);
    if (s == nullptr)
      return plain_->Query(t_ns, pose) == contact::PoseBuffer::Status::kOk;
    Eigen::Quaterniond g;
    Eigen::Vector3d w;
    if (!s->Gyro(t_ns, &g, &w)) return false;
    if (s->buffer->Query(t_ns, pose) != contact::PoseBuffer::Status::kOk)
      // Before the segment's first mocap sample or across a mocap gap.
      return plain_->Query(t_ns, pose) == contact::PoseBuffer::Status::kOk;
    // R_WB Exp(δ) = D Exp(δ_D) G: δ = G⁻¹ δ_D, and the fit's attitude
    // covariance is isotropic, so it holds for δ as it is.
    pose->q_WB = (pose->q_WB * g).normalized();
    pose->w_WB = pose->q_WB * w;
    *aided = true;
    return true;
  }
  /// True when t is in no gyro segment.
  bool InGap(int64_t t_ns) const { return ok() && SegmentAt(t_ns) == nullptr; }

 private:
  static constexpr int64_t kMaxGyroGap_ns = 100'000'000;  // as the localiser's
  struct Segment {
    std::vector<int64_t> t;
    std::vector<Eigen::Quaterniond> g;
    std::vector<Eigen::Vector3d> w;
    std::unique_ptr<contact::PoseBuffer> buffer;
    // G and the rate at t (the rate linear between the samples around t).
    bool Gyro(int64_t t_ns, Eigen::Quaterniond* g_t, Eigen::Vector3d* w_t) const {
      if (t.size() < 2 || t_ns < t.front() || t_ns > t.back()) return false;
      const size_t b = std::max<size_t>(
          1, static_cast<size_t>(std::upper_bound(t.begin(), t.end(), t_ns) - t.begin()));
      const size_t i = std::min(b, t.size() - 1) - 1;
      const double h = (t[i + 1] - t[i]) * 1e-9, tau = (t_ns - t[i]) * 1e-9;
      const Eigen::Vector3d dw =
          h > 0 ? Eigen::Vector3d((w[i + 1] - w[i]) / h) : Eigen::Vector3d::Zero();
      *w_t = w[i] + dw * tau;
      *g_t = (g[i] * Eigen::Quaterniond(
                         common::so3::Exp<double>(w[i] * tau + 0.5 * dw * tau * tau)))
                 .normalized();
      return true;
    }
  };
  const Segment* SegmentAt(int64_t t_ns) const {
    // The last segment starting at or before t, if t is within it.
    auto it =
        std::upper_bound(segments_.begin(), segments_.end(), t_ns,
                         [](int64_t t, const Segment& s) { return t < s.t.front(); });
    if (it == segments_.begin()) return nullptr;
    --it;
    return t_ns <= it->t.back() ? &*it : nullptr;
  }
  std::vector<Segment> segments_;
  std::unique_ptr<contact::PoseBuffer> plain_;
  std::vector<Gap> gaps_;
};

// ---------------------------------------------------------------- IMU channels

// The operator of the IMU channels on a PoseBuffer: at t, the angular
// velocity of the attitude fit (B) and the central difference of the
// velocity fits at t ± w (W). False when a query fails or bridges a gap.
struct Derivatives {
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();
  Eigen::Vector3d w_B = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();
  double att_var = 0.0;  ///< Roll/pitch variance of the attitude fit (rad²).
};

bool Differentiate(const contact::PoseBuffer& buffer, double t_s, double w,
                   Derivatives* d) {
  contact::PoseEstimate lo, mid, hi;
  auto query = [&](double t, contact::PoseEstimate* e) {
    return buffer.Query(static_cast<int64_t>(std::llround(t * 1e9)), e) ==
               contact::PoseBuffer::Status::kOk &&
           !e->bridged_gap;
  };
  if (!query(t_s - w, &lo) || !query(t_s, &mid) || !query(t_s + w, &hi)) return false;
  d->q_WB = mid.q_WB;
  d->w_B = mid.q_WB.conjugate() * mid.w_WB;
  d->a_W = (hi.v_WB - lo.v_WB) / (2.0 * w);
  d->att_var = 0.5 * (mid.cov_rot(0, 0) + mid.cov_rot(1, 1));
  return true;
}

// The weights with which the operator at t = 0 takes the samples of a
// stream at `rate_hz` (sample i at i / rate_hz, i = -m … m): each sample in
// turn carries a unit impulse (all others zero) and the operator's output is
// its weight. kind 0: a position sample (→ acceleration); 1: an attitude
// sample about x (→ angular rate); 2: an accelerometer sample, integrated
// twice as the IMU is (→ acceleration); 3: a gyro sample, integrated once
// (→ angular rate).
std::vector<double> OperatorWeights(contact::PoseBuffer::Options opt, double rate_hz,
                                    double w, int kind) {
  opt.latency_s = 0.0;
  opt.p_BM.setZero();
  opt.outlier_sigmas = 0.0;
  opt.rate_hz = rate_hz;
  const double h = 1.0 / rate_hz;
  const int m = static_cast<int>(std::ceil((w + opt.half_window_s) * rate_hz)) + 2;
  opt.capacity = 2 * m + 4;
  constexpr double kEps = 1e-4;  // Attitude impulses: small, the fit is linear.
  std::vector<double> c(2 * m + 1, 0.0);
  for (int i = -m; i <= m; ++i) {
    contact::PoseBuffer b(opt);
    for (int k = -m; k <= m; ++k) {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      Eigen::Vector3d rot = Eigen::Vector3d::Zero();
      if (kind == 0 && k == i) p.x() = 1.0;
      if (kind == 1 && k == i) rot.x() = kEps;
      if (kind == 2 && k > i) p.x() = (k - i) * h * h;
      if (kind == 3 && k > i) rot.x() = kEps * h;
      b.Push(static_cast<int64_t>(std::llround(k * h * 1e9)), p,
             Eigen::Quaterniond(common::so3::Exp<double>(rot)));
    }
    Derivatives d;
    if (!Differentiate(b, 0.0, w, &d)) continue;
    c[i + m] = kind == 0 || kind == 2 ? d.a_W.x() : d.w_B.x() / kEps;
  }
  return c;
}

// Σ_i c_i c_{i+s}: the operator's output autocovariance at a shift of s
// samples for white unit input (s = 0: its noise gain Σ c²).
double Autocovariance(const std::vector<double>& c, size_t s) {
  double sum = 0.0;
  for (size_t i = 0; i + s < c.size(); ++i) sum += c[i] * c[i + s];
  return sum;
}

void ImuChannels(const LogData& data, const config::SystemConfig& cfg,
                 const ReplayOptions& o, double t_first,
                 const std::vector<ResidualRow>& frame_row,
                 const std::vector<uint8_t>& frame_has_row, ReplayResult* out) {
  if (data.imu.size() < 16 || data.mocap.size() < 16) return;
  const config::ImuConfig& ic = cfg.sensors.imu;
  const double w = o.imu_diff_window_s;
  contact::PoseBuffer::Options ao = contact::PoseBuffer::Options::FromConfig(cfg);
  ao.capacity = static_cast<int>(data.mocap.size()) + 8;
  contact::PoseBuffer mocap(ao);
  for (const io::MocapRow& r : data.mocap) mocap.Push(r.stamp_ns, r.p_WM, r.q_WM);

  // The IMU's pseudo-trajectory goes through the same smoother, at its rate.
  contact::PoseBuffer::Options bo = ao;
  bo.latency_s = 0.0;
  bo.p_BM.setZero();
  bo.outlier_sigmas = 0.0;
  bo.rate_hz = ic.rate_hz;
  bo.noise_std_m = ic.accel_noise_std_m_s2;
  bo.noise_std_rad = ic.gyro_noise_std_rad_s;
  bo.capacity = static_cast<int>(data.imu.size()) + 8;
  const double mocap_hz = cfg.sensors.mocap.rate_hz;
  const std::array<std::vector<double>, 4> weights = {
      OperatorWeights(ao, mocap_hz, w, 1), OperatorWeights(bo, ic.rate_hz, w, 3),
      OperatorWeights(ao, mocap_hz, w, 0), OperatorWeights(bo, ic.rate_hz, w, 2)};
  const std::array<double, 4> rates = {mocap_hz, ic.rate_hz, mocap_hz, ic.rate_hz};
  const std::array<double, 4> noise2 = {
      cfg.sensors.mocap.noise_std_rad * cfg.sensors.mocap.noise_std_rad,
      ic.gyro_noise_std_rad_s * ic.gyro_noise_std_rad_s,
      cfg.sensors.mocap.noise_std_m * cfg.sensors.mocap.noise_std_m,
      ic.accel_noise_std_m_s2 * ic.accel_noise_std_m_s2};
  for (int k = 0; k < 4; ++k) out->imu_noise_gain[k] = Autocovariance(weights[k], 0);
  const std::array<double, 4>& g = out->imu_noise_gain;
  const double var_gyro = g[0] * noise2[0] + g[1] * noise2[1];
  const double var_accel = g[2] * noise2[2] + g[3] * noise2[3];
  // The rows' autocorrelation under the model, at lags of whole rows: the
  // two streams' operator autocovariances, weighted by their noise. (The
  // accelerometer's σ_att² share is left out, taken as white.)
  for (int ch = 0; ch < 2; ++ch) {
    std::vector<double>& acf = out->imu_row_acf[ch];
    acf.assign(1, 1.0);
    const double var = ch == 0 ? var_gyro : var_accel;
    if (!(var > 0)) continue;
    for (size_t lag = 1;; ++lag) {
      double cov = 0.0;
      bool inside = false;
      for (int j = 2 * ch; j < 2 * ch + 2; ++j) {
        const auto s =
            static_cast<size_t>(std::llround(lag * rates[j] / o.imu_row_rate_hz));
        if (s < weights[j].size()) inside = true;
        cov += noise2[j] * Autocovariance(weights[j], s);
      }
      if (!inside) break;
      acf.push_back(cov / var);
    }
  }

  // Frames' instants, for the nearest frame of an IMU row.
  std::vector<double> t_row;
  std::vector<size_t> row_frame;
  for (size_t i = 0; i < frame_row.size(); ++i)
    if (frame_has_row[i]) {
      t_row.push_back(frame_row[i].t_s);
      row_frame.push_back(i);
    }
  if (t_row.empty()) return;

  struct Sample {
    double t_s;
    Eigen::Vector3d r;  // Residual, B.
    double var_xy_extra;
  };
  std::array<std::vector<Sample>, 2> samples;  // gyro, accel
  const double max_step = 1.5 / ic.rate_hz;
  const double margin = w + ao.half_window_s + 1.5 / ic.rate_hz;
  const double row_period = 1.0 / o.imu_row_rate_hz;
  out->imu_row_rate_hz = o.imu_row_rate_hz;
  const size_t n = data.imu.size();
  size_t a = 0;
  while (a < n) {
    // A segment: consecutive IMU samples (no gap) with a mocap attitude.
    contact::PoseBuffer imu(bo);
    Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
    Eigen::Vector3d p = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
    Eigen::Vector3d a_prev = Eigen::Vector3d::Zero(), w_prev = Eigen::Vector3d::Zero();
    size_t b = a;
    double t_prev = 0.0;
    for (; b < n; ++b) {
      const double t = data.imu[b].stamp_ns * 1e-9;
      contact::PoseEstimate pose;
      if (mocap.Query(data.imu[b].stamp_ns, &pose) != contact::PoseBuffer::Status::kOk)
        break;
      const Eigen::Vector3d a_W = pose.q_WB * data.imu[b].a_B -
                                  Eigen::Vector3d(0.0, 0.0, estimation::kGravity_m_s2);
      const Eigen::Vector3d w_B = data.imu[b].w_B;
      if (b == a) {
        q = pose.q_WB;
      } else {
        const double h = t - t_prev;
        if (!(h > 0) || h > max_step) break;
        const Eigen::Vector3d v_next = v + 0.5 * h * (a_prev + a_W);
        p += 0.5 * h * (v + v_next);
        v = v_next;
        q = (q * Eigen::Quaterniond(
                     common::so3::Exp<double>(Eigen::Vector3d(0.5 * h * (w_prev + w_B)))))
                .normalized();
      }
      imu.Push(data.imu[b].stamp_ns, p, q);
      a_prev = a_W;
      w_prev = w_B;
      t_prev = t;
    }
    if (b == a) {  // No pose at this sample.
      ++a;
      continue;
    }
    const double t_lo = data.imu[a].stamp_ns * 1e-9 + margin;
    const double t_hi = data.imu[b - 1].stamp_ns * 1e-9 - margin;
    double next_row = t_lo;
    for (size_t j = a; j < b; ++j) {
      const double t = data.imu[j].stamp_ns * 1e-9;
      if (t < next_row || t > t_hi) continue;
      next_row = t + row_period - 0.5 / ic.rate_hz;
      Derivatives dm, di;
      if (!Differentiate(mocap, t, w, &dm) || !Differentiate(imu, t, w, &di)) continue;
      samples[0].push_back({t, di.w_B - dm.w_B, 0.0});
      samples[1].push_back(
          {t, dm.q_WB.conjugate() * (di.a_W - dm.a_W),
           estimation::kGravity_m_s2 * estimation::kGravity_m_s2 * dm.att_var});
    }
    a = b;
  }

  for (int ch = 0; ch < 2; ++ch) {
    const std::vector<Sample>& s = samples[ch];
    if (s.size() < 8) continue;
    const int channel = ch == 0 ? kImuGyro : kImuAccel;
    const double var = ch == 0 ? var_gyro : var_accel;
    std::array<double, 3>& bias = ch == 0 ? out->imu_gyro_bias : out->imu_accel_bias;
    for (int axis = 0; axis < 3; ++axis) {
      auto sigma2 = [&](const Sample& x) {
        return var + (axis < 2 ? x.var_xy_extra : 0.0);
      };
      // The constant bias of the axis: the weighted mean residual.
      double num = 0.0, den = 0.0;
      for (const Sample& x : s) {
        num += x.r[axis] / sigma2(x);
        den += 1.0 / sigma2(x);
      }
      bias[axis] = num / den;
      size_t k = 0;
      for (const Sample& x : s) {
        const double ts = x.t_s - t_first;
        while (k + 1 < t_row.size() &&
               std::abs(t_row[k + 1] - ts) <= std::abs(t_row[k] - ts))
          ++k;
        ResidualRow row = frame_row[row_frame[k]];
        row.t_s = ts;
        row.z = (x.r[axis] - bias[axis]) / std::sqrt(sigma2(x));
        out->channels[channel].push_back(row);
      }
    }
  }
}

// The replay's free rod: the single-mode model, or with higher_modes the
// modal model, as the simulator's truth rod (sim/truth_rod.h) takes them.
// Its state is set from a deflection (a contact or a hold: the static shape
// of the tip at the chord ψ, y(L) = L tan ψ, as TruthRod::Hold) and
// corrected along two probes' states (the settle window's fit), so that
// the modes the correction does not touch keep what the release gave them.
class ReplayRod {
 public:
  explicit ReplayRod(const config::SystemConfig& cfg)
      : single_(cfg.rod, cfg.tip, cfg.model, cfg.fluid_density()) {
    if (cfg.model.higher_modes.enabled) {
      modal_.emplace(cfg.rod, cfg.tip, cfg.model, cfg.fluid_density());
      model::ModalRodDynamics unit = *modal_;
      unit.SetStaticTipLoad(1.0);
      const double tip = unit.Deflection(single_.statics().length());
      for (int i = 0; i < modal_->num_modes(); ++i) shape_[i] = unit.q(i) / tip;
    }
  }
  const model::RodStatics& statics() const { return single_.statics(); }
  double psi() const { return modal_ ? modal_->ChordAngle() : single_.psi(); }
  double BaseMoment() const {
    return modal_ ? modal_->BaseMoment() : single_.BaseMoment();
  }
  void Reset() {
    single_.Reset();
    if (modal_) modal_->Reset();
  }
  void Step(double h, const model::RodBaseMotion& base) {
    if (modal_)
      modal_->Step(h, base);
    else
      single_.Step(h, base);
  }
  /// The static shape of the chord ψ moving at ψ̇ (the modal rod: every mode
  /// in the static shape's proportion, y(L) = L tan ψ).
  void SetState(double psi, double psi_dot) {
    single_.SetState(psi, psi_dot);
    if (!modal_) return;
    const double L = single_.statics().length();
    const double y = L * std::tan(psi);
    const double y_dot = L * psi_dot / (std::cos(psi) * std::cos(psi));
    for (int i = 0; i < modal_->num_modes(); ++i)
      modal_->SetModeState(i, shape_[i] * y, shape_[i] * y_dot);
  }
  /// The state moved by xa / sa of the way to `a`'s and xb / sb of the way
  /// to `b`'s (the probes: the state perturbed by sa and by sb, stepped as
  /// this one; the dynamics are linear in the state but for the drag).
  void Correct(const ReplayRod& a, double xa, double sa, const ReplayRod& b, double xb,
               double sb) {
    if (!modal_) {
      const double d_psi = xa * (a.single_.psi() - single_.psi()) / sa +
                           xb * (b.single_.psi() - single_.psi()) / sb;
      const double d_rate = xa * (a.single_.psi_dot() - single_.psi_dot()) / sa +
                            xb * (b.single_.psi_dot() - single_.psi_dot()) / sb;
      single_.SetState(single_.psi() + d_psi, single_.psi_dot() + d_rate);
      return;
    }
    for (int i = 0; i < modal_->num_modes(); ++i) {
      const double q = modal_->q(i), r = modal_->q_dot(i);
      modal_->SetModeState(
          i, q + xa * (a.modal_->q(i) - q) / sa + xb * (b.modal_->q(i) - q) / sb,
          r + xa * (a.modal_->q_dot(i) - r) / sa + xb * (b.modal_->q_dot(i) - r) / sb);
    }
  }

 private:
  model::RodDynamics single_;
  std::optional<model::ModalRodDynamics> modal_;
  std::array<double, model::ModalRodDynamics::kMaxModes> shape_{};  // q per m of y(L)
};

}  // namespace

const char* ChannelName(int channel) {
  static const char* names[kNumChannels] = {"motor_theta",    "moment_free",
                                            "contact_normal", "imu_gyro",
                                            "imu_accel",      "contact_force"};
  FEELER_CHECK(channel >= 0 && channel < kNumChannels) << "channel " << channel;
  return names[channel];
}

const char* RegimeName(int index) {
  static const char* names[kNumRegimes] = {
      "free_sweep", "contact_loading", "contact_unloading", "turnaround",
      "rov_still",  "rov_moving",      "deflected",         "fast_sweep"};
  FEELER_CHECK(index >= 0 && index < kNumRegimes) << "regime " << index;
  return names[index];
}

const char* RegressorName(int regressor) {
  static const char* names[kNumRegressors] = {
      "theta_dot", "theta_ddot", "theta_dot_abs_theta_dot", "rov_abs_v_v", "psi",
      "psi2",      "psi3",       "sign_theta_dot",          "time",        "theta"};
  FEELER_CHECK(regressor >= 0 && regressor < kNumRegressors) << "regressor " << regressor;
  return names[regressor];
}

bool ReplayOptions::IsValid(std::string* error) const {
  if (!(motor_model_std_rad >= 0))
    return common::Fail(error, "motor_model_std_rad must be >= 0");
  if (!(moment_model_std_N_m >= 0))
    return common::Fail(error, "moment_model_std_N_m must be >= 0");
  if (!(settle_s >= 0)) return common::Fail(error, "settle_s must be >= 0");
  if (!(surface_radius_m > 0)) return common::Fail(error, "surface_radius_m must be > 0");
  if (!(deflected_rad >= 0)) return common::Fail(error, "deflected_rad must be >= 0");
  if (!(nu_dot_window_s >= 0)) return common::Fail(error, "nu_dot_window_s must be >= 0");
  if (!(imu_diff_window_s > 0))
    return common::Fail(error, "imu_diff_window_s must be > 0");
  if (!(imu_row_rate_hz > 0)) return common::Fail(error, "imu_row_rate_hz must be > 0");
  if (min_neighbours < 3) return common::Fail(error, "min_neighbours must be >= 3");
  if (command_hold != "auto" && command_hold != "hold" && command_hold != "linear")
    return common::Fail(
        error, "command_hold must be auto, hold or linear, got '" + command_hold + "'");
  return true;
}

ReplayOptions ReplayOptions::FromConfig(const config::SystemConfig& config) {
  ReplayOptions o;
  o.moment_model_std_N_m = config.contact.free_model_abs_std_N_m;
  o.moment_model_rel_std = config.contact.free_model_rel_std;
  return o;
}

EffectValues ModelValues(const config::SystemConfig& model) {
  EffectValues v;
  v.time_offset_s = model.contact.time_offset_s;
  v.stiffness_scale =
      model.model.stiffness_scale.enabled ? model.model.stiffness_scale.value : 1.0;
  v.drag_scale = model.model.quadratic_drag.enabled ? 1.0 : 0.0;
  v.added_mass_scale = model.model.added_mass.enabled ? 1.0 : 0.0;
  v.backlash_rad =
      model.model.motor_backlash.enabled ? model.model.motor_backlash.value : 0.0;
  v.tip_radius_m = model.model.tip_sphere_radius.enabled ? model.tip.radius_m : 0.0;
  v.lever_arm_x_m = model.sensors.mocap.p_BM_m.x();
  v.lever_arm_y_m = model.sensors.mocap.p_BM_m.y();
  v.lever_arm_z_m = model.sensors.mocap.p_BM_m.z();
  v.tip_mass_kg = model.tip.mass_kg;
  v.rod_length_m = model.rod.length_m;
  v.large_deflection = model.model.large_deflection.enabled ? 1.0 : 0.0;
  v.higher_modes = model.model.higher_modes.enabled ? 1.0 : 0.0;
  v.friction_mu =
      model.model.contact_friction.enabled ? model.model.contact_friction.value : 0.0;
  return v;
}

config::SystemConfig ApplyEffects(const config::SystemConfig& model,
                                  const EffectValues& v) {
  config::SystemConfig c = model;
  const EffectValues base = ModelValues(model);
  c.contact.time_offset_s = v.time_offset_s;
  c.model.stiffness_scale.enabled =
      v.stiffness_scale != 1.0 || model.model.stiffness_scale.enabled;
  c.model.stiffness_scale.value = v.stiffness_scale;
  // Drag and added mass: the configured coefficients are scale 1 whether or
  // not the model switches them on.
  c.model.quadratic_drag.enabled = v.drag_scale > 0.0;
  c.rod.drag_coefficient = model.rod.drag_coefficient * std::max(0.0, v.drag_scale);
  c.tip.drag_coefficient = model.tip.drag_coefficient * std::max(0.0, v.drag_scale);
  c.model.added_mass.enabled = v.added_mass_scale > 0.0;
  c.rod.added_mass_coefficient =
      model.rod.added_mass_coefficient * std::max(0.0, v.added_mass_scale);
  c.tip.added_mass_coefficient =
      model.tip.added_mass_coefficient * std::max(0.0, v.added_mass_scale);
  c.model.motor_backlash.enabled = v.backlash_rad > 0.0;
  c.model.motor_backlash.value = std::max(0.0, v.backlash_rad);
  // The tip sphere: its radius in the contact geometry and, through
  // tip.radius_m, in the free rod's sphere drag (∝ r²) and added mass
  // (∝ r³); its mass stays the configured sphere's. At 0 (the model without
  // the sphere) the contact takes no radius and the rod keeps the configured
  // sphere's drag and added mass, as the simulator's rod does with the
  // configured radius.
  c.model.tip_sphere_radius.enabled = v.tip_radius_m > 0.0;
  if (v.tip_radius_m > 0.0) c.tip.radius_m = v.tip_radius_m;
  c.sensors.mocap.p_BM_m =
      Eigen::Vector3d(v.lever_arm_x_m, v.lever_arm_y_m, v.lever_arm_z_m);
  if (v.tip_mass_kg > 0.0) c.tip.mass_kg = v.tip_mass_kg;
  if (v.rod_length_m > 0.0) c.rod.length_m = v.rod_length_m;
  c.model.large_deflection.enabled = v.large_deflection > 0.5;
  c.model.higher_modes.enabled = v.higher_modes > 0.5;
  c.model.contact_friction.enabled = v.friction_mu > 0.0;
  c.model.contact_friction.value = std::max(0.0, v.friction_mu);
  (void)base;
  return c;
}

void SetFriction(double mu, ReplayResult* r) {
  std::vector<ResidualRow>& rows = r->channels[kContactForce];
  FEELER_CHECK(rows.size() == r->force_rows.size()) << "SetFriction: rows";
  for (size_t k = 0; k < rows.size(); ++k) {
    const ReplayResult::ForceRow& f = r->force_rows[k];
    rows[k].z = (f.alpha + std::atan(mu * f.slip)) / f.sigma;
  }
}

ReplayResult Replay(const LogData& data, const config::SystemConfig& model,
                    const EffectValues& values, const ReplayOptions& o,
                    const std::vector<uint8_t>* contact_mask) {
  ReplayResult out;
  const config::SystemConfig cfg = ApplyEffects(model, values);
  const size_t n = data.haptic.size();
  FEELER_CHECK(n > 0 && data.commands.size() >= 2) << "Replay: LoadLogData's checks";

  // The frames with the candidate sensor effects taken off.
  const double tick = kTwoPi / cfg.motor.ticks_per_rev;
  std::vector<sensors::HapticSample> frames = data.haptic;
  std::vector<double> t_frame(n);  // true sampling instants (s)
  const double latency = cfg.sensors.ft.latency_s + values.time_offset_s;
  for (size_t i = 0; i < n; ++i) {
    sensors::HapticSample& s = frames[i];
    s.theta1 = sensors::WrapAngle(s.theta1 - values.encoder_offset_ticks * tick);
    const double dt_zero = s.stamp_ns * 1e-9 - data.zero_stamp_s;
    s.wrench_A[5] -= values.ft_bias_drift_N_m_s * dt_zero;
    s.wrench_A[1] -= values.ft_bias_drift_N_m_s / cfg.rod.length_m * dt_zero;
    t_frame[i] = s.stamp_ns * 1e-9 - latency;
  }
  const double t_first = data.haptic.front().stamp_ns * 1e-9;
  out.duration_s = (data.haptic.back().stamp_ns - data.haptic.front().stamp_ns) * 1e-9;
  out.frame_rate_hz = n > 1 ? (n - 1) / std::max(1e-9, out.duration_s) : 0.0;

  std::vector<double> enc_theta(n);
  for (size_t i = 0; i < n; ++i) enc_theta[i] = frames[i].theta1;
  const bool sorted = std::is_sorted(t_frame.begin(), t_frame.end());
  const MotorTrace motor =
      ReplayMotor(data, cfg, o.command_hold, t_frame.back() + 0.01,
                  sorted ? t_frame : std::vector<double>(), enc_theta,
                  o.fit_step_instants, &out.command_steps_fitted);

  // Contacts and poses from the localiser (mission logs with motion capture).
  std::vector<contact::FrameResult> loc(n);
  std::vector<bool> has_loc(n, false);
  const bool mission = !data.bench && !data.mocap.empty();
  std::vector<GyroAidedPoses::Gap> imu_gaps;
  if (mission) {
    size_t next = 0;
    auto on_frame = [&](const contact::FrameResult& r) {
      while (next < n && frames[next].stamp_ns < r.stamp_ns) ++next;
      if (next < n && frames[next].stamp_ns == r.stamp_ns) {
        loc[next] = r;
        has_loc[next] = true;
      }
    };
    std::unique_ptr<GyroAidedPoses> aided;
    if (o.gyro_aided_poses) {
      const auto ns = [](double t) {
        return static_cast<int64_t>(std::llround(t * 1e9));
      };
      aided = std::make_unique<GyroAidedPoses>(data, cfg, ns(t_frame.front()),
                                               ns(t_frame.back()));
      if (!aided->ok()) {
        if (!data.imu.empty())
          out.warnings.push_back(
              "gyro-aided poses: no gap-free IMU segment with motion capture; the "
              "plain mocap smoother throughout");
        aided.reset();
      } else {
        imu_gaps = aided->gaps();
      }
    }
    contact::LogLocaliser::PoseSource source;
    if (aided)
      source = [&aided, &out](int64_t t_ns, contact::PoseEstimate* pose) {
        bool from_gyro = false;
        const bool ok = aided->Query(t_ns, pose, &from_gyro);
        if (ok) ++(from_gyro ? out.aided_pose_frames : out.plain_pose_frames);
        return ok;
      };
    contact::LogLocaliser localiser(cfg, on_frame, source);
    // The marker sits at p_BM on the body (mocap_lever_arm): the
    // localiser's PoseBuffer (or GyroAidedPoses) moves it to the body's
    // origin with cfg's p_BM (X_WB = X_WM X_BM⁻¹), so the marker's pose goes
    // in as logged. The IMU channels below keep the mocap's own smoother:
    // they compare the two sensors, so the gyro must not be in the pose.
    // The gyro drives the detector's free rod as in `reconstruct`
    // (LocaliseLog): the streams go in by stamp.
    size_t m = 0, g = 0;
    for (size_t i = 0; i < n; ++i) {
      while (m < data.mocap.size() && data.mocap[m].stamp_ns <= frames[i].stamp_ns) {
        localiser.PushMocap(data.mocap[m].stamp_ns, data.mocap[m].p_WM,
                            data.mocap[m].q_WM);
        ++m;
      }
      while (g < data.imu.size() && data.imu[g].stamp_ns <= frames[i].stamp_ns) {
        localiser.PushGyro(data.imu[g].stamp_ns, data.imu[g].w_B);
        ++g;
      }
      localiser.PushHaptic(frames[i]);
    }
    for (; m < data.mocap.size(); ++m)
      localiser.PushMocap(data.mocap[m].stamp_ns, data.mocap[m].p_WM, data.mocap[m].q_WM);
    for (; g < data.imu.size(); ++g)
      localiser.PushGyro(data.imu[g].stamp_ns, data.imu[g].w_B);
    localiser.Finish();
    out.taps = localiser.counts().taps;
  }
  // The ROV's acceleration in B (u̇, v̇, ṙ): central differences of the
  // localiser's body velocities over ±nu_dot_window_s (the simulator's rod
  // is driven with it: τ_inertial = −m L e⊥·a_WA).
  std::vector<Eigen::Vector3d> nu_frame(n, Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> nu_dot_frame(n, Eigen::Vector3d::Zero());
  if (mission && o.nu_dot_window_s > 0) {
    std::vector<double> t_valid;
    std::vector<size_t> idx;
    for (size_t i = 0; i < n; ++i) {
      if (!has_loc[i] || !loc[i].pose_valid) continue;
      const contact::FrameResult& r = loc[i];
      const Eigen::Matrix3d R_BW = r.pose.q_WB.conjugate().toRotationMatrix();
      const Eigen::Vector3d v_B = R_BW * r.pose.v_WB;
      nu_frame[i] = Eigen::Vector3d(v_B.x(), v_B.y(), r.pose.w_WB.z());
      t_valid.push_back(frames[i].stamp_ns * 1e-9);
      idx.push_back(i);
    }
    size_t lo = 0, hi = 0;
    for (size_t a = 0; a < idx.size(); ++a) {
      while (lo < a && t_valid[a] - t_valid[lo] > o.nu_dot_window_s) ++lo;
      while (hi + 1 < idx.size() && t_valid[hi + 1] - t_valid[a] <= o.nu_dot_window_s)
        ++hi;
      const double dt = t_valid[hi] - t_valid[lo];
      if (dt > 0.5 * o.nu_dot_window_s)
        nu_dot_frame[idx[a]] = (nu_frame[idx[hi]] - nu_frame[idx[lo]]) / dt;
    }
  }
  // The side the wall deflects the rod to: the sign of most contact moments.
  int contact_side = 0;
  if (mission) {
    int64_t positive = 0, negative = 0;
    for (size_t i = 0; i < n; ++i)
      if (has_loc[i] && loc[i].in_contact)
        (frames[i].gamma() > 0 ? positive : negative)++;
    if (positive + negative > 0) contact_side = positive >= negative ? 1 : -1;
  }

  ReplayRod rod(cfg);
  const double c = rod.statics().stiffness();
  out.stiffness_N_m_rad = c;
  const Eigen::Vector3d p_BA(cfg.joint.offset_m, 0.0, cfg.joint.height_m);
  const double sigma_theta =
      std::sqrt(tick * tick / 12.0 + o.motor_model_std_rad * o.motor_model_std_rad);
  const double sigma_mz = std::hypot(cfg.sensors.ft.noise_std[5], o.moment_model_std_N_m);
  const double rel = o.moment_model_rel_std;
  FEELER_CHECK(!contact_mask || contact_mask->size() == n) << "Replay: contact mask size";
  out.contact.assign(n, 0);
  out.moment_pred.assign(n, std::numeric_limits<double>::quiet_NaN());

  // |θ̇| scale for the turnaround regime.
  std::vector<double> speeds;
  speeds.reserve(n);
  for (size_t i = 0; i < n; ++i)
    if (motor.Has(t_frame[i])) speeds.push_back(std::abs(motor.ThetaDot(t_frame[i])));
  double p90 = 0.0;
  if (!speeds.empty()) {
    const size_t k = speeds.size() * 9 / 10;
    std::nth_element(speeds.begin(), speeds.begin() + k, speeds.end());
    p90 = speeds[k];
  }

  std::vector<size_t> contact_idx;
  std::vector<size_t> moment_frame;  // The frame of each moment row.
  std::vector<double> moment_sigma;  // Its σ (N·m).
  std::vector<ResidualRow> contact_rows;
  // Per contact_idx entry: 1 when the free rod explains the frame, the first
  // of a contact whose moment is within kOnsetFreeSigmas σ of the free rod's
  // (the localiser's onset early, the rod bent by its own drag and inertia):
  // its force is the free rod's, across the chord, and carries no contact
  // normal for the contact-force channel.
  std::vector<uint8_t> contact_onset_free;
  constexpr double kOnsetFreeSigmas = 3.0;
  // Each frame's regimes and regressors (t_s < 0: no row), for the IMU rows.
  std::vector<ResidualRow> frame_row(n);
  std::vector<uint8_t> frame_has_row(n, 0);
  const size_t n_zero = static_cast<size_t>(std::max(1, cfg.decoder.bias_samples));
  // The free rod's share of the decoder's zero (model::FreeRodZero, as the
  // contact filter takes it): the model over the zero window's frames.
  model::FreeRodZero zero;
  // The decoder holds a zero window's frames until its mean is known and
  // emits every one of them with that mean taken off (HapticSample::
  // zero_window), so the model's moment over the whole window is taken off
  // each of them too, not its running mean over the frames so far: a first
  // pass up to the last zero frame gives each window's mean (window_zero[w],
  // NaN until known), the second replays the log with it. A ROV that turns
  // from the start (calib_yaw: the free rod's Γ 0 → 11 mN·m → −0.2 mN·m over
  // the first 50 frames) made the running mean up to 4.7 mN·m off the
  // window's (4 σ_Mz) on the window's frames.
  size_t last_zero_frame = 0;
  int max_zero_window = 0;
  for (size_t i = 0; i < n; ++i)
    if (frames[i].zero_window > 0) {
      last_zero_frame = i;
      max_zero_window = std::max(max_zero_window, frames[i].zero_window);
    }
  std::vector<double> window_zero(static_cast<size_t>(max_zero_window) + 1,
                                  std::numeric_limits<double>::quiet_NaN());
  for (int pass = max_zero_window > 0 ? 0 : 1; pass < 2; ++pass) {
    const bool zero_pass = pass == 0;
    contact_idx.clear();
    moment_frame.clear();
    moment_sigma.clear();
    contact_rows.clear();
    contact_onset_free.clear();
    std::fill(frame_row.begin(), frame_row.end(), ResidualRow());
    std::fill(frame_has_row.begin(), frame_has_row.end(), 0);
    zero = model::FreeRodZero();
    out.contact.assign(n, 0);
    out.moment_pred.assign(n, std::numeric_limits<double>::quiet_NaN());
    out.channels[kMotor].clear();
    out.channels[kMoment].clear();
    out.contact_frames = 0;
    out.contact_frame_index.clear();
    double t_rod = motor.t0;
    rod.Reset();
    // Leaving a contact (or a hold) the rod's state is not measured: the
    // replay restarts it from the last contact frame's deflection at rest, but
    // the rod left the surface between frames and moving. Two probe rods, one
    // with the deflection and one with its rate perturbed, give the moment's
    // sensitivity to that state over the settle window (whose frames are not
    // scored); the window's measured moments fix the state by least squares
    // before the first scored frame. Without it a lightly damped rod (air)
    // rings at its resonance with a phase error of up to one frame period.
    constexpr double kProbePsi_rad = 1e-4, kProbePsiDot_rad_s = 1e-2;
    ReplayRod probe_psi = rod, probe_rate = rod;
    bool fitting_release = false;
    Eigen::Matrix2d release_normal = Eigen::Matrix2d::Zero();
    Eigen::Vector2d release_rhs = Eigen::Vector2d::Zero();
    double yaw = 0.0;
    Eigen::Vector3d nu = Eigen::Vector3d::Zero();
    double prev_rate = 0.0, prev_rate_t = 0.0;  // the last posed frame's yaw rate
    bool has_prev_rate = false;
    const double max_yaw_accel = cfg.sensors.mocap.max_angular_accel_rad_s2;
    Eigen::Vector3d nu_dot = Eigen::Vector3d::Zero();
    Eigen::Vector2d v_W = Eigen::Vector2d::Zero();
    double last_contact_t = -1e9;
    double prev_abs_gamma = 0.0;
    bool prev_in_contact = false;  // the last replayed frame's decision
    bool rod_started = false;
    int zero_index = 0;
    for (size_t i = 0; i < n; ++i) {
      if (zero_pass && i > last_zero_frame) break;
      const double ti = t_frame[i];
      if (!motor.Has(ti)) continue;
      const sensors::HapticSample& s = frames[i];
      const double gamma = s.gamma();
      const double th = motor.Theta(ti), thd = motor.ThetaDot(ti),
                   thdd = motor.ThetaDdot(ti);

      // The yaw acceleration over the interval to this frame, as the detector
      // takes it (contact::ContactEstimator): the change of the yaw rate (the
      // gyro's, in the localiser's pose) since the last posed frame, bounded by
      // what the ROV can do; none across a frame without a pose. The central
      // difference over ±nu_dot_window_s spread a controller's rate step (0 to
      // ≈ 0.9 rad/s within two IMU samples) over 0.2 s and missed the kick it
      // gives the rod (calib_yaw's clean logs: the free rod's Γ residual at
      // the turns, mean z² 1.77 on the tenth of the frames with the largest
      // yaw acceleration).
      if (mission) {
        double yaw_accel = 0.0;
        if (has_loc[i] && loc[i].pose_valid && has_prev_rate) {
          const double dt = ti - prev_rate_t;
          if (dt > 0.0 && dt <= cfg.contact.max_frame_gap_s)
            yaw_accel = std::clamp((loc[i].pose.w_WB.z() - prev_rate) / dt,
                                   -max_yaw_accel, max_yaw_accel);
        }
        nu_dot.z() = yaw_accel;
      }
      // Advance the free rod to ti under the latest base motion.
      if (!rod_started) {  // At rest at the start, as the log's FT zero assumes.
        rod.Reset();
        t_rod = ti;
        rod_started = true;
      }
      // Within the interval the yaw rate goes linearly from the last posed
      // frame's to this frame's (the yaw acceleration above), and the yaw
      // with it: held at the last frame's, the rate lagged by up to a frame
      // (0.36 rad/s a frame in calib_yaw's yaw steps) in the rod's drag and
      // inertia, and the free rod's Γ left the model by up to 4 σ for 50 ms
      // after every step (noise-free truth against the replay, seed 102).
      const double t_interval = has_prev_rate ? prev_rate_t : t_rod;
      while (t_rod < ti - 1e-12) {
        const double h = std::min(kMotorDt, ti - t_rod);
        const double tau = std::max(0.0, t_rod - t_interval);
        Eigen::Vector3d nu_t = nu;
        nu_t.z() += nu_dot.z() * tau;
        const double yaw_t = yaw + nu.z() * tau + 0.5 * nu_dot.z() * tau * tau;
        const model::RodBaseMotion base =
            model::MakeRodBaseMotion(yaw_t, nu_t, nu_dot, p_BA, motor.Out(t_rod),
                                     motor.OutDot(t_rod), motor.OutDdot(t_rod));
        rod.Step(h, base);
        if (fitting_release) {
          probe_psi.Step(h, base);
          probe_rate.Step(h, base);
        }
        t_rod += h;
      }
      if (fitting_release && ti - last_contact_t > o.settle_s) {
        // The state that fits the settle window (weak priors: 0.05 rad, 5 rad/s).
        fitting_release = false;
        Eigen::Matrix2d a = release_normal;
        a(0, 0) += 1.0 / (0.05 * 0.05);
        a(1, 1) += 1.0 / (5.0 * 5.0);
        const Eigen::Vector2d x = a.ldlt().solve(release_rhs);
        if (x.allFinite())
          rod.Correct(probe_psi, x[0], kProbePsi_rad, probe_rate, x[1],
                      kProbePsiDot_rad_s);
      }
      const double gamma_pred = rod.BaseMoment();
      // The decoder zeroed Γ with the mean of its zero frames (HapticSample::
      // zero_window): the model's moment over the same frames is taken off its
      // prediction (a rezero's window starts a new mean).
      if (s.zero_window != 0) {
        if (s.zero_window != zero_index) {
          zero.Restart();
          zero_index = s.zero_window;
        }
        zero.Add(gamma_pred, rod.psi(), cfg.rod.length_m);
        if (zero_pass) window_zero[static_cast<size_t>(zero_index)] = zero.moment();
      }
      const double gamma_zero =
          !zero_pass && zero_index > 0 &&
                  std::isfinite(window_zero[static_cast<size_t>(zero_index)])
              ? window_zero[static_cast<size_t>(zero_index)]
              : zero.moment();
      out.moment_pred[i] = gamma_pred - gamma_zero;

      bool in_contact = false;
      bool pose_ok = !mission;
      if (mission && has_loc[i]) {
        const contact::FrameResult& r = loc[i];
        in_contact = r.in_contact;
        if (r.pose_valid) {
          pose_ok = true;
          yaw = r.pose.yaw();
          const Eigen::Matrix3d R_BW = r.pose.q_WB.conjugate().toRotationMatrix();
          const Eigen::Vector3d v_B = R_BW * r.pose.v_WB;
          nu = Eigen::Vector3d(v_B.x(), v_B.y(), r.pose.w_WB.z());
          nu_dot = nu_dot_frame[i];
          v_W = r.pose.v_WB.head<2>();
          prev_rate = r.pose.w_WB.z();
          prev_rate_t = ti;
          has_prev_rate = true;
        }
      }
      // A stationary reference cannot hold a deflection: something holds the rod.
      const double sigma_gamma = std::hypot(sigma_mz, rel * (gamma_pred - gamma_zero));
      if (!in_contact &&
          std::abs(gamma - (gamma_pred - gamma_zero)) > o.hold_sigma * sigma_mz &&
          ti - o.hold_still_s > motor.t0 &&
          std::abs(motor.Reference(ti) - motor.Reference(ti - o.hold_still_s)) < 1e-9 &&
          std::abs(thd) < 1e-3)
        in_contact = true;
      // A graze too light or too short for the localiser (a crest of a
      // corrugated wall touched for one frame): the free rod cannot leave its
      // model by the detector's margin towards the wall's side by itself.
      if (!in_contact && contact_side != 0 &&
          contact_side * (gamma - (gamma_pred - gamma_zero)) > o.hold_sigma * sigma_mz)
        in_contact = true;
      out.contact[i] = in_contact ? 1 : 0;
      // A contact (or a hold) is detected once its moment stands out of the
      // noise by the detector's margin; it began when the moment started to
      // leave the free rod's. The free frames just before the onset whose
      // residual already points the same way beyond 2 σ belong to it.
      if (in_contact && !contact_mask && i > 0 && !out.contact[i - 1]) {
        const double dev = gamma - (gamma_pred - gamma_zero);
        std::vector<ResidualRow>& free_rows = out.channels[kMoment];
        while (!free_rows.empty() && !moment_frame.empty() &&
               ti - t_frame[moment_frame.back()] < o.hold_still_s &&
               free_rows.back().z * dev > 0 && std::abs(free_rows.back().z) > 2.0) {
          out.contact[moment_frame.back()] = 1;
          free_rows.pop_back();
          moment_frame.pop_back();
          moment_sigma.pop_back();
        }
      }
      // The frames' decisions of another replay (the model's own), so that a
      // candidate is judged on the same frames.
      if (contact_mask) in_contact = (*contact_mask)[i] != 0;

      ResidualRow row;
      row.t_s = ti - t_first;
      // ψ from the measured moment through the model's rod law (the
      // elastica's with large deflection), as the contact filter, the
      // localiser and the restart below take it.
      const double psi = rod.statics().DeflectionFromMoment(gamma + gamma_zero);
      const double ang = yaw + th;
      const Eigen::Vector2d e_perp(-std::sin(ang), std::cos(ang));
      const double v_perp = e_perp.dot(v_W);
      row.x = {thd,
               thdd,
               thd * std::abs(thd),
               v_perp * std::abs(v_perp),
               psi,
               psi * psi,
               psi * psi * psi,
               static_cast<double>((thd > 0) - (thd < 0)),
               row.t_s,
               th};
      const double speed = v_W.norm();
      uint8_t rov = (!mission || speed < o.rov_still_m_s) ? kRovStill : kRovMoving;
      if (in_contact)
        row.regimes = (std::abs(gamma) >= prev_abs_gamma ? kLoading : kUnloading) | rov;
      else
        row.regimes =
            (std::abs(thd) < o.turnaround_ratio * p90 ? kTurnaround : kFreeSweep) | rov;
      prev_abs_gamma = std::abs(gamma);
      if (std::abs(psi) > o.deflected_rad) row.regimes |= kDeflected;
      if (std::abs(thd) > 0.5 * p90) row.regimes |= kFastSweep;
      frame_row[i] = row;
      frame_has_row[i] = 1;

      // Motor channel: every frame.
      ResidualRow mrow = row;
      // Between commands θ* is interpolated: up to a quarter of the commands'
      // second difference off at a corner (a turnaround), through the servo.
      const double sigma_ref = 0.25 * motor.Bend(ti);
      mrow.z = sensors::WrapAngle(s.theta1 - th) / std::hypot(sigma_theta, sigma_ref);
      out.channels[kMotor].push_back(mrow);

      // At a contact's first frame the rod still runs free from the last frame:
      // its moment there is the free rod's prediction.
      // The model's own replay decides it; a candidate's replay takes that
      // decision with the mask (2), so that every candidate scores the same
      // rows whatever its prediction or the mask's back-filled onsets.
      bool onset_free;
      if (contact_mask) {
        onset_free = (*contact_mask)[i] == 2;
      } else {
        onset_free =
            in_contact && !prev_in_contact &&
            std::abs(gamma - (gamma_pred - gamma_zero)) < kOnsetFreeSigmas * sigma_gamma;
        if (onset_free) out.contact[i] = 2;
      }
      prev_in_contact = in_contact;
      if (in_contact) {
        ++out.contact_frames;
        last_contact_t = ti;
        rod.SetState(rod.statics().DeflectionFromMoment(gamma + gamma_zero), 0.0);
        probe_psi = rod;
        probe_psi.SetState(rod.psi() + kProbePsi_rad, 0.0);
        probe_rate = rod;
        probe_rate.SetState(rod.psi(), kProbePsiDot_rad_s);
        fitting_release = true;
        release_normal.setZero();
        release_rhs.setZero();
        if (mission && loc[i].pose_valid && loc[i].in_contact) {
          out.contact_frame_index.push_back(i);
          contact_idx.push_back(i);
          contact_onset_free.push_back(onset_free ? 1 : 0);
          contact_rows.push_back(row);
        }
      } else if (fitting_release) {
        const Eigen::Vector2d jac(
            (probe_psi.BaseMoment() - gamma_pred) / kProbePsi_rad,
            (probe_rate.BaseMoment() - gamma_pred) / kProbePsiDot_rad_s);
        const double w = 1.0 / (sigma_gamma * sigma_gamma);
        release_normal += w * jac * jac.transpose();
        release_rhs += w * jac * (gamma - (gamma_pred - gamma_zero));
      } else if (pose_ok && ti - last_contact_t > o.settle_s) {
        ResidualRow grow = row;
        grow.z = (gamma - (gamma_pred - gamma_zero)) / sigma_gamma;
        out.channels[kMoment].push_back(grow);
        moment_frame.push_back(i);
        moment_sigma.push_back(sigma_gamma);
      }
    }
  }  // pass

  // The decoder's zero is the mean of its first bias_samples frames, noise
  // included: every later moment carries that mean's error, a constant of
  // σ_Mz / √bias_samples (0.14 σ at 50 frames), which a drift or a drag
  // would otherwise fit. It is profiled out: the free rows' weighted mean
  // residual, shrunk by its prior N(0, σ_Mz² / bias_samples); the prior's
  // cost (offset² / prior variance) is the replay's, so that an effect whose
  // mean the offset absorbs (a drift) still pays for it.
  if (!moment_sigma.empty()) {
    const double prior_var =
        cfg.sensors.ft.noise_std[5] * cfg.sensors.ft.noise_std[5] / n_zero;
    double num = 0.0, den = prior_var > 0 ? 1.0 / prior_var : 0.0;
    std::vector<ResidualRow>& rows = out.channels[kMoment];
    for (size_t a = 0; a < rows.size(); ++a) {
      num += rows[a].z / moment_sigma[a];
      den += 1.0 / (moment_sigma[a] * moment_sigma[a]);
    }
    const double offset = den > 0 ? num / den : 0.0;
    for (size_t a = 0; a < rows.size(); ++a) rows[a].z -= offset / moment_sigma[a];
    out.zero_offset_N_m = offset;
    out.zero_offset_cost = prior_var > 0 ? offset * offset / prior_var : 0.0;
  }

  if (mission && !contact_idx.empty()) {
    std::vector<double> res, sig;
    std::vector<bool> ok;
    std::vector<Eigen::Vector2d> line_normal;
    std::vector<double> line_angle_var;
    SurfaceResiduals(loc, contact_idx, o, &res, &sig, &ok, &line_normal, &line_angle_var);
    for (size_t a = 0; a < contact_idx.size(); ++a) {
      if (!ok[a]) continue;
      ResidualRow row = contact_rows[a];
      row.z = res[a] / sig[a];
      out.channels[kContactNormal].push_back(row);
    }
    // The same zero's share of (Fx, Fy): the free rod's base force over the
    // decoder's frames (calib_yaw: the ROV turns from the start, Γ up to
    // 11 mN·m in them, F_y off by −6 mN for the whole log).
    out.zero_force_N = zero.force();
    std::vector<bool> force_ok = ok;
    for (size_t a = 0; a < contact_idx.size(); ++a)
      if (contact_onset_free[a]) force_ok[a] = false;
    ContactForceRows(loc, frames, t_frame, contact_idx, contact_rows, force_ok,
                     line_normal, line_angle_var, cfg, values.friction_mu,
                     out.zero_force_N, o, &out.channels[kContactForce], &out.force_rows);
  }
  if (mission) ImuChannels(data, cfg, o, t_first, frame_row, frame_has_row, &out);
  // The gyro's gaps: their frames' poses are the plain mocap smoother's.
  for (const GyroAidedPoses::Gap& g : imu_gaps) {
    ReplayResult::ImuGap e;
    e.start_s = g.start_ns * 1e-9 - t_first;
    e.length_s = (g.end_ns - g.start_ns) * 1e-9;
    for (size_t i = 0; i < n; ++i) {
      const int64_t t = static_cast<int64_t>(std::llround(t_frame[i] * 1e9));
      if (out.contact[i] && t >= g.start_ns && t <= g.end_ns) ++e.contact_frames;
    }
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "IMU gap at t = %.3f s for %.3f s: the plain mocap smoother's poses "
                  "in place of the gyro-aided ones there (%lld contact frames)",
                  e.start_s, e.length_s, static_cast<long long>(e.contact_frames));
    out.warnings.push_back(buf);
    out.imu_gaps.push_back(e);
  }
  return out;
}

}  // namespace feeler::diagnosis
