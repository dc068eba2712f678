#include "feeler/diagnosis/replay.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "feeler/common/check.h"
#include "feeler/common/error.h"
#include "feeler/contact/log_localiser.h"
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
  double Reference(double t) const { return Lerp(reference, (t - t0) / kMotorDt); }
  double Bend(double t) const { return Lerp(bend, (t - t0) / kMotorDt); }
};

MotorTrace ReplayMotor(const LogData& data, const config::SystemConfig& cfg,
                       const std::string& hold_mode, double t_end) {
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
  m.reference.resize(n);
  m.bend.resize(n);
  model::MotorModel motor(cfg.motor, cfg.model, kMotorDt);
  motor.Reset(ref.front() * cfg.motor.steady_state_ratio);
  size_t k = 0;
  for (size_t j = 0; j < n; ++j) {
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
    motor.Step(r);
  }
  // Rates by differences of θ on the grid, as the simulator takes them:
  // MotorModel::theta_ddot() leaves out the zero's b1·u̇ term, which a ramp
  // (a sweep) makes −b1 · gain · θ̇* (≈ −4 rad/s² at 0.5 rad/s).
  for (size_t j = 0; j < n; ++j) {
    const size_t a = j > 0 ? j - 1 : 0, b = std::min(n - 1, j + 1);
    m.theta_dot[j] = (m.theta[b] - m.theta[a]) / ((b - a) * kMotorDt);
  }
  for (size_t j = 0; j < n; ++j) {
    const size_t a = j > 0 ? j - 1 : 0, b = std::min(n - 1, j + 1);
    m.theta_ddot[j] = (m.theta_dot[b] - m.theta_dot[a]) / ((b - a) * kMotorDt);
  }
  return m;
}

// The fused surface, locally: in the sweep plane (the contact model is
// planar, SYSTEM.md §7; walls are vertical), a line through the contacts of
// the other taps within the radius and at the same height (±2 cm); the
// residual is the point's distance to it along the line's normal. Only
// points with neighbours on both sides along the line are used.
void SurfaceResiduals(const std::vector<contact::FrameResult>& frames,
                      const std::vector<size_t>& contact_idx, const ReplayOptions& o,
                      std::vector<double>* residual, std::vector<double>* sigma,
                      std::vector<bool>* valid) {
  constexpr double kSameHeight_m = 0.02;
  const size_t n = contact_idx.size();
  residual->assign(n, 0.0);
  sigma->assign(n, 1.0);
  valid->assign(n, false);
  const double r2 = o.surface_radius_m * o.surface_radius_m;
  std::vector<size_t> nb;
  for (size_t a = 0; a < n; ++a) {
    const contact::ContactPoint& pa = frames[contact_idx[a]].point;
    nb.clear();
    for (size_t b = 0; b < n; ++b) {
      const contact::ContactPoint& pb = frames[contact_idx[b]].point;
      if (pb.tap == pa.tap) continue;
      const Eigen::Vector3d d = pb.p_WC - pa.p_WC;
      if (d.head<2>().squaredNorm() <= r2 && std::abs(d.z()) < kSameHeight_m)
        nb.push_back(b);
    }
    if (static_cast<int>(nb.size()) < o.min_neighbours) continue;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (size_t b : nb) mean += frames[contact_idx[b]].point.p_WC.head<2>();
    mean /= nb.size();
    Eigen::Matrix2d S = Eigen::Matrix2d::Zero();
    for (size_t b : nb) {
      const Eigen::Vector2d d = frames[contact_idx[b]].point.p_WC.head<2>() - mean;
      S += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(S);
    // Neighbours bunched in a blob give no direction: skip.
    if (!(es.eigenvalues()[1] > 4.0 * es.eigenvalues()[0])) continue;
    const Eigen::Vector2d normal = es.eigenvectors().col(0);
    // Interpolate, never extrapolate: neighbours on both sides along the line.
    const Eigen::Vector2d along = es.eigenvectors().col(1);
    double lo = 0.0, hi = 0.0;
    for (size_t b : nb) {
      const double u =
          along.dot(frames[contact_idx[b]].point.p_WC.head<2>() - pa.p_WC.head<2>());
      lo = std::min(lo, u);
      hi = std::max(hi, u);
    }
    if (!(lo < 0.0 && hi > 0.0)) continue;
    double var_sum = 0.0;
    for (size_t b : nb)
      var_sum +=
          normal.dot(frames[contact_idx[b]].point.cov_W.topLeftCorner<2, 2>() * normal);
    const double var_plane = var_sum / nb.size() / nb.size();
    const double var_point = normal.dot(pa.cov_W.topLeftCorner<2, 2>() * normal);
    (*residual)[a] = normal.dot(pa.p_WC.head<2>() - mean);
    (*sigma)[a] = std::sqrt(std::max(1e-14, var_point + var_plane));
    (*valid)[a] = true;
  }
}

}  // namespace

const char* ChannelName(int channel) {
  static const char* names[kNumChannels] = {"motor_theta", "moment_free",
                                            "contact_normal"};
  FEELER_CHECK(channel >= 0 && channel < kNumChannels) << "channel " << channel;
  return names[channel];
}

const char* RegimeName(int index) {
  static const char* names[kNumRegimes] = {"free_sweep",        "contact_loading",
                                           "contact_unloading", "turnaround",
                                           "rov_still",         "rov_moving"};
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
  (void)base;
  return c;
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

  const MotorTrace motor = ReplayMotor(data, cfg, o.command_hold, t_frame.back() + 0.01);

  // Contacts and poses from the localiser (mission logs with motion capture).
  std::vector<contact::FrameResult> loc(n);
  std::vector<bool> has_loc(n, false);
  const bool mission = !data.bench && !data.mocap.empty();
  if (mission) {
    size_t next = 0;
    contact::LogLocaliser localiser(cfg, [&](const contact::FrameResult& r) {
      while (next < n && frames[next].stamp_ns < r.stamp_ns) ++next;
      if (next < n && frames[next].stamp_ns == r.stamp_ns) {
        loc[next] = r;
        has_loc[next] = true;
      }
    });
    size_t m = 0;
    for (size_t i = 0; i < n; ++i) {
      while (m < data.mocap.size() && data.mocap[m].stamp_ns <= frames[i].stamp_ns) {
        localiser.PushMocap(data.mocap[m].stamp_ns, data.mocap[m].p_WM,
                            data.mocap[m].q_WM);
        ++m;
      }
      localiser.PushHaptic(frames[i]);
    }
    for (; m < data.mocap.size(); ++m)
      localiser.PushMocap(data.mocap[m].stamp_ns, data.mocap[m].p_WM, data.mocap[m].q_WM);
    localiser.Finish();
    out.taps = localiser.counts().taps;
  }

  model::RodDynamics rod(cfg.rod, cfg.tip, cfg.model, cfg.fluid_density());
  const double c = rod.statics().stiffness();
  out.stiffness_N_m_rad = c;
  const Eigen::Vector3d p_BA(cfg.joint.offset_m, 0.0, cfg.joint.height_m);
  const double sigma_theta =
      std::sqrt(tick * tick / 12.0 + o.motor_model_std_rad * o.motor_model_std_rad);
  const double sigma_mz = std::hypot(cfg.sensors.ft.noise_std[5], o.moment_model_std_N_m);
  const double rel = o.moment_model_rel_std;
  FEELER_CHECK(!contact_mask || contact_mask->size() == n) << "Replay: contact mask size";
  out.contact.assign(n, 0);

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

  double t_rod = motor.t0;
  rod.Reset();
  double yaw = 0.0;
  Eigen::Vector3d nu = Eigen::Vector3d::Zero();
  Eigen::Vector2d v_W = Eigen::Vector2d::Zero();
  double last_contact_t = -1e9;
  double prev_abs_gamma = 0.0;
  std::vector<size_t> contact_idx;
  std::vector<ResidualRow> contact_rows;
  bool rod_started = false;
  const size_t n_zero = static_cast<size_t>(std::max(1, cfg.decoder.bias_samples));
  double zero_sum = 0.0;
  int zero_count = 0;
  for (size_t i = 0; i < n; ++i) {
    const double ti = t_frame[i];
    if (!motor.Has(ti)) continue;
    const sensors::HapticSample& s = frames[i];
    const double gamma = s.gamma();
    const double th = motor.Theta(ti), thd = motor.ThetaDot(ti),
                 thdd = motor.ThetaDdot(ti);

    // Advance the free rod to ti under the latest base motion.
    if (!rod_started) {  // At rest at the start, as the log's FT zero assumes.
      rod.Reset();
      t_rod = ti;
      rod_started = true;
    }
    while (t_rod < ti - 1e-12) {
      const double h = std::min(kMotorDt, ti - t_rod);
      const model::RodBaseMotion base = model::MakeRodBaseMotion(
          yaw, nu, Eigen::Vector3d::Zero(), p_BA, motor.Theta(t_rod),
          motor.ThetaDot(t_rod), motor.ThetaDdot(t_rod));
      rod.Step(h, base);
      t_rod += h;
    }
    const double gamma_pred = rod.BaseMoment();
    // The decoder zeroed Γ with the mean of its first frames: the model's
    // moment over the same frames is taken off its prediction.
    if (i < n_zero) {
      zero_sum += gamma_pred;
      ++zero_count;
    }
    const double gamma_zero = zero_count > 0 ? zero_sum / zero_count : 0.0;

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
        v_W = r.pose.v_WB.head<2>();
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
    out.contact[i] = in_contact ? 1 : 0;
    // The frames' decisions of another replay (the model's own), so that a
    // candidate is judged on the same frames.
    if (contact_mask) in_contact = (*contact_mask)[i] != 0;

    ResidualRow row;
    row.t_s = ti - t_first;
    const double psi = gamma / c;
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

    // Motor channel: every frame.
    ResidualRow mrow = row;
    // Between commands θ* is interpolated: up to a quarter of the commands'
    // second difference off at a corner (a turnaround), through the servo.
    const double sigma_ref = 0.25 * motor.Bend(ti);
    mrow.z = sensors::WrapAngle(s.theta1 - th) / std::hypot(sigma_theta, sigma_ref);
    out.channels[kMotor].push_back(mrow);

    if (in_contact) {
      ++out.contact_frames;
      last_contact_t = ti;
      rod.SetState(rod.statics().DeflectionFromMoment(gamma + gamma_zero), 0.0);
      if (mission && loc[i].pose_valid && loc[i].in_contact) {
        out.contact_frame_index.push_back(i);
        contact_idx.push_back(i);
        contact_rows.push_back(row);
      }
    } else if (pose_ok && ti - last_contact_t > o.settle_s) {
      ResidualRow grow = row;
      grow.z = (gamma - (gamma_pred - gamma_zero)) / sigma_gamma;
      out.channels[kMoment].push_back(grow);
    }
  }

  if (mission && !contact_idx.empty()) {
    std::vector<double> res, sig;
    std::vector<bool> ok;
    SurfaceResiduals(loc, contact_idx, o, &res, &sig, &ok);
    for (size_t a = 0; a < contact_idx.size(); ++a) {
      if (!ok[a]) continue;
      ResidualRow row = contact_rows[a];
      row.z = res[a] / sig[a];
      out.channels[kContactNormal].push_back(row);
    }
  }
  return out;
}

}  // namespace feeler::diagnosis
