#include "feeler/sim/simulator.h"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <sstream>

#include "feeler/common/so3.h"
#include "feeler/geometry/wall.h"
#include "feeler/model/motor.h"
#include "feeler/model/rov.h"
#include "feeler/sensors/encoder.h"
#include "feeler/sensors/haptic_frame.h"
#include "sim/motor_reference.h"
#include "sim/truth_rod.h"

namespace feeler::sim {
namespace {

constexpr double kGravity = 9.81;
using Vector6d = Eigen::Matrix<double, 6, 1>;

inline int64_t ToNs(double t_s) {
  return kLogEpochNs + static_cast<int64_t>(std::llround(t_s * 1e9));
}

// The state sampled by the sensors, interpolated between physics steps.
struct Snapshot {
  double t = 0.0;
  Eigen::Vector3d eta = Eigen::Vector3d::Zero();  // x, y, yaw
  double z = 0.0;
  Eigen::Vector3d nu = Eigen::Vector3d::Zero();
  Eigen::Vector3d nu_dot = Eigen::Vector3d::Zero();
  double z_dot = 0.0;
  double z_ddot = 0.0;
  double theta_servo = 0.0;  // encoder angle
  double theta = 0.0;        // antenna base angle (after backlash)
  double psi = 0.0;
  double gamma = 0.0;
  bool contact = false;
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();
};

Snapshot Lerp(const Snapshot& a, const Snapshot& b, double s) {
  Snapshot o = b;
  o.t = a.t + s * (b.t - a.t);
  o.eta = a.eta + s * (b.eta - a.eta);
  o.eta[2] = a.eta[2] + s * sensors::WrapAngle(b.eta[2] - a.eta[2]);
  o.z = a.z + s * (b.z - a.z);
  o.nu = a.nu + s * (b.nu - a.nu);
  o.nu_dot = a.nu_dot + s * (b.nu_dot - a.nu_dot);
  o.z_dot = a.z_dot + s * (b.z_dot - a.z_dot);
  o.z_ddot = a.z_ddot + s * (b.z_ddot - a.z_ddot);
  o.theta_servo = a.theta_servo + s * (b.theta_servo - a.theta_servo);
  o.theta = a.theta + s * (b.theta - a.theta);
  o.psi = a.psi + s * (b.psi - a.psi);
  o.gamma = a.gamma + s * (b.gamma - a.gamma);
  o.p_WT = a.p_WT + s * (b.p_WT - a.p_WT);
  o.contact = s < 0.5 ? a.contact : b.contact;
  return o;
}

Eigen::Isometry3d PoseOf(const Snapshot& s) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(s.eta[0], s.eta[1], s.z);
  X.linear() = Eigen::AngleAxisd(s.eta[2], Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return X;
}

bool InIntervals(double t, const config::Rows& rows) {
  for (const auto& r : rows)
    if (r.size() == 2 && t >= r[0] && t < r[1]) return true;
  return false;
}

config::TipConfig TruthTip(const config::TipConfig& configured, const SimEffects& fx) {
  config::TipConfig tip = configured;
  if (!fx.model.tip_sphere_radius.enabled)
    tip.radius_m = 0.0;
  else if (fx.model.tip_sphere_radius.value > 0)
    tip.radius_m = fx.model.tip_sphere_radius.value;
  return tip;
}

config::SystemConfig WithMedium(const config::SystemConfig& system,
                                const std::string& medium) {
  config::SystemConfig s = system;
  s.medium = medium;
  return s;
}

}  // namespace

std::string SimulationSummary::BriefReport() const {
  std::ostringstream s;
  s << "simulated " << simulated_s << " s in " << wall_clock_s << " s ("
    << (wall_clock_s > 0 ? simulated_s / wall_clock_s : 0) << "x real time), " << steps
    << " steps\n"
    << "haptic frames " << haptic_frames << " (" << contact_frames << " in contact, "
    << saturated_frames << " saturated), max |psi| " << max_abs_psi_rad << " rad\n"
    << "mocap " << mocap_samples << " (" << mocap_dropped << " occluded), imu "
    << imu_samples << ", depth " << depth_samples << "\n";
  if (unresolved_contacts)
    s << "warning: " << unresolved_contacts
      << " steps with a head-on contact the rod model cannot resolve (deflection held)\n";
  return s.str();
}

// ---------------------------------------------------------------- state

struct Simulator::Impl {
  Impl(const Scenario& scenario, const config::SystemConfig& system,
       std::unique_ptr<geometry::Wall> wall_in)
      : sc(scenario),
        sys(WithMedium(system, scenario.medium)),
        fx(sc.effects),
        bench(sc.setup == "bench"),
        commanded(!bench && sc.motion.type == "wall_follow"),
        rod(sys, TruthTip(sys.tip, fx), fx.model),
        statics(rod.statics()),
        dt(1.0 / sc.physics_rate_hz),
        motor(sys.motor, fx.model, dt),
        rov(sys.rov, sys.joint),
        wall(std::move(wall_in)),
        contact_model(wall.get(), &statics, sys.rod, fx.model),
        reference(sc.motor, bench ? 2.0 : 1.5, sc.duration_s),
        ft(sys.sensors.ft),
        steps(static_cast<int64_t>(std::ceil(sc.duration_s / dt))) {}

  void Start();
  Snapshot SnapshotNow(double t, const RodContact* c) const;
  void StepRov(double t);
  void SampleHaptic(double t);
  void SampleOthers(double t);
  bool Step();

  const Scenario sc;
  const config::SystemConfig sys;
  const SimEffects& fx;
  const bool bench;
  const bool commanded;  // wall_follow: commands come from SetCommand()
  TruthRod rod;
  const model::RodStatics& statics;
  const double dt;
  model::MotorModel motor;
  model::RovModel rov;
  std::unique_ptr<geometry::Wall> wall;
  const RodContactModel contact_model;
  MotorReference reference;
  const config::FtSensorConfig& ft;
  const int64_t steps;

  std::vector<SimulationListener*> listeners;
  ExternalCommand command;
  SimulationSummary summary;
  std::string error;
  int64_t k = 0;  // steps done

  RodContact contact_prev, contact_cur;  // The contact after the last step, and now.

  // Random streams, one per sensor so that changing one leaves the others.
  std::mt19937_64 rng_haptic, rng_mocap, rng_imu, rng_depth;
  std::normal_distribution<double> N01{0.0, 1.0};

  // FT sensor: a constant zero offset per log plus noise at the datasheet level.
  Vector6d ft_offset;
  Eigen::Matrix<double, 6, 6> volts_from_wrench;
  Eigen::Matrix<double, 6, 6> R_SA6;
  sensors::FrameLimits limits;
  int encoder_offset_ticks = 0;
  double haptic_latency = 0.0;
  Eigen::Vector3d p_BM;
  Eigen::Vector3d p_BA;

  Snapshot prev, cur;
  double theta_out_prev = 0.0, theta_out_dot_prev = 0.0;
  double psi_measured = 0.0;  // What the hold regulator sees (noisy Γ / c).
  Eigen::Vector3d f_B_antenna = Eigen::Vector3d::Zero();
  double m_z_antenna = 0.0;
  size_t waypoint = 0;

  // Sensor schedules (true sampling instants); regular instants as index ×
  // period (no drift from repeated addition).
  double haptic_period = 0.0, t_haptic = 0.0;
  double mocap_period = 0.0, t_mocap = 0.0;
  double imu_period = 0.0, t_imu = 0.0;
  double depth_period = 0.0, t_depth = 0.0;
  double cmd_period = 0.0, t_cmd = 0.0;
  int64_t n_mocap = 0, n_imu = 0, n_depth = 0, n_cmd = 0;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();
  double theta_ref = 0.0;
  char frame[sensors::kHapticFrameLength + 1];
};

void Simulator::Impl::Start() {
  const uint64_t seed = static_cast<uint64_t>(sc.seed) * 7919;
  rng_haptic.seed(seed + 1);
  rng_mocap.seed(seed + 2);
  rng_imu.seed(seed + 3);
  rng_depth.seed(seed + 4);
  for (int i = 0; i < 6; ++i) ft_offset[i] = 5.0 * ft.noise_std[i] * N01(rng_haptic);
  volts_from_wrench = ft.calibration.inverse();
  R_SA6.setZero();
  R_SA6.topLeftCorner<3, 3>() = ft.mounting.transpose();
  R_SA6.bottomRightCorner<3, 3>() = ft.mounting.transpose();
  limits = sensors::FrameLimits{ft.adc_range_v, ft.ticks_min, ft.ticks_max};
  encoder_offset_ticks = fx.encoder_offset.enabled
                             ? static_cast<int>(std::lround(fx.encoder_offset.value))
                             : 0;
  haptic_latency = ft.latency_s + (fx.time_offset.enabled ? fx.time_offset.value : 0.0);
  p_BM = fx.mocap_lever_arm.enabled ? fx.lever_arm_m : sys.sensors.mocap.p_BM_m;

  model::RovState s0;
  s0.eta = Eigen::Vector3d(sc.start.x_m, sc.start.y_m, sc.start.yaw_rad);
  s0.z = -sc.start.depth_m;
  rov.Reset(s0);
  motor.Reset(reference.InitialAngle());
  rod.Reset();
  p_BA = rov.p_BA();

  prev = cur = SnapshotNow(0.0, nullptr);
  theta_out_prev = motor.output_angle();
  haptic_period = 1.0 / ft.rate_hz;
  t_haptic = 0.5 * haptic_period;
  mocap_period = 1.0 / sys.sensors.mocap.rate_hz;
  imu_period = 1.0 / sys.sensors.imu.rate_hz;
  depth_period = 1.0 / sys.sensors.depth.rate_hz;
  cmd_period = 1.0 / sc.motor.command_rate_hz;
  theta_ref = reference.InitialAngle();
  command.theta_ref_rad = theta_ref;
  frame[sensors::kHapticFrameLength] = '\0';
}

Snapshot Simulator::Impl::SnapshotNow(double t, const RodContact* c) const {
  Snapshot s;
  s.t = t;
  s.eta = rov.state().eta;
  s.z = rov.state().z;
  s.z_dot = rov.state().z_dot;
  s.z_ddot = rov.z_ddot();
  s.nu = rov.state().nu;
  s.nu_dot = rov.nu_dot();
  s.theta_servo = motor.theta();
  s.theta = motor.output_angle();
  s.contact = c && c->in_contact();
  s.psi = s.contact ? c->psi : rod.psi();
  s.gamma = s.contact ? c->gamma : rod.FreeMoment();
  s.p_WT = s.contact ? c->p_WT : statics.TipPositionInW(PoseOf(s), p_BA, s.theta, s.psi);
  return s;
}

// Motion reference → thrust → one ROV step.
void Simulator::Impl::StepRov(double t) {
  model::RovInput in;
  in.f_B_antenna = f_B_antenna;
  in.m_z_antenna = m_z_antenna;
  double depth_ref = sc.start.depth_m;
  for (const auto& p : sc.depth.passes)
    if (t >= p[0]) depth_ref = p[1];
  const model::RovState& st = rov.state();
  Eigen::Vector3d nu_ref = Eigen::Vector3d::Zero();
  if (commanded) {
    nu_ref = command.nu_ref_B;
  } else if (sc.motion.type == "constant_velocity") {
    nu_ref = sc.motion.velocity_B;
  } else if (sc.motion.type == "waypoints") {
    const auto& w = sc.motion.waypoints[waypoint];
    const Eigen::Vector2d e_W(w[0] - st.eta[0], w[1] - st.eta[1]);
    const double dist = e_W.norm();
    if (dist < sc.motion.arrive_radius_m && waypoint + 1 < sc.motion.waypoints.size())
      ++waypoint;
    const double c = std::cos(st.eta[2]), s = std::sin(st.eta[2]);
    const Eigen::Vector2d e_B(c * e_W.x() + s * e_W.y(), -s * e_W.x() + c * e_W.y());
    const double speed = std::min(sc.motion.speed_m_s, 0.5 * dist);
    if (dist > 1e-9) nu_ref.head<2>() = speed * e_B / dist;
    nu_ref[2] = sc.motion.yaw_gain_per_s * sensors::WrapAngle(w[3] - st.eta[2]);
    depth_ref = w[2];
  }
  // Feed-forward of the damping plus a proportional velocity loop.
  const Eigen::Vector3d mass(sys.rov.mass_kg - sys.rov.added_mass_x_kg,
                             sys.rov.mass_kg - sys.rov.added_mass_y_kg,
                             sys.rov.inertia_zz_kg_m2 - sys.rov.added_mass_yaw_kg_m2);
  const Eigen::Vector3d tau_des =
      rov.Damping(nu_ref) +
      sc.motion.velocity_gain_per_s * mass.cwiseProduct(nu_ref - st.nu);
  model::RovModel::Vector6d wrench = model::RovModel::Vector6d::Zero();
  wrench << tau_des[0], tau_des[1], 0, 0, 0, tau_des[2];
  const model::RovModel::Vector6d thrust = rov.AllocateThrust(wrench);
  in.tau = model::RovModel::PlanarWrench(rov.WrenchFromThrust(thrust));
  in.z_reference = -depth_ref;
  rov.Step(dt, in);
}

bool Simulator::Impl::Step() {
  if (k >= steps || !error.empty()) return false;
  ++k;
  const double t = k * dt;
  if (!bench) StepRov(t);

  // ---- motor
  theta_ref = commanded ? command.theta_ref_rad : reference.Value(t, dt, psi_measured);
  motor.Step(theta_ref);
  const double theta_out = motor.output_angle();
  const double theta_out_dot = (theta_out - theta_out_prev) / dt;
  const double theta_out_ddot = (theta_out_dot - theta_out_dot_prev) / dt;
  theta_out_prev = theta_out;
  theta_out_dot_prev = theta_out_dot;

  // ---- rod: free step, then the contact constraint
  const model::RovState& st = rov.state();
  const model::RodBaseMotion base = model::MakeRodBaseMotion(
      st.eta[2], st.nu, rov.nu_dot(), p_BA, theta_out, theta_out_dot, theta_out_ddot);
  const double psi_before = rod.psi();
  rod.Save();
  const bool finger = sc.motor.release_psi_rad != 0.0 && t >= 1.0 && t < 2.0;
  if (finger) {
    // A finger holds the tip: ψ ramps to release_psi over [1, 1.5] s, then holds.
    const double psi = sc.motor.release_psi_rad * std::min(1.0, (t - 1.0) / 0.5);
    rod.Hold(psi, (psi - psi_before) / dt);
  } else {
    rod.Step(dt, base);
  }
  contact_prev = contact_cur;
  contact_cur = RodContact();
  if (wall) {
    const Eigen::Isometry3d X_WB = PoseOf(SnapshotNow(t, nullptr));
    const RodBase rb{X_WB * p_BA, st.eta[2] + theta_out};
    contact_cur = contact_model.Resolve(rb, rod.psi(), contact_prev);
    if (contact_cur.unresolved) {
      // No deflection below 1.4 rad keeps the tip out: the rod meets the
      // surface head-on (it would buckle or slip sideways, which a single
      // bending mode cannot do). Hold the last deflection and count it.
      ++summary.unresolved_contacts;
      rod.Restore();
      contact_cur.psi = psi_before;
    } else if (contact_cur.in_contact()) {
      rod.Constrain(dt, base, contact_cur);
    }
  }
  const bool contact = contact_cur.in_contact();
  if (!std::isfinite(rod.psi())) {
    error = "the rod state became non-finite at t = " + std::to_string(t) +
            " s (contact with the wall could not be resolved)";
    return false;
  }
  // Reaction on the ROV (quasi-static): the contact force transmitted to the
  // base, rotated from A into B; moment Γ at A.
  {
    const Eigen::Vector2d f = contact_cur.force_A;
    const double c = std::cos(theta_out), s = std::sin(theta_out);
    f_B_antenna = contact
                      ? Eigen::Vector3d(c * f.x() - s * f.y(), s * f.x() + c * f.y(), 0)
                      : Eigen::Vector3d::Zero();
    m_z_antenna = contact ? contact_cur.gamma : 0.0;
  }
  prev = cur;
  cur = SnapshotNow(t, &contact_cur);
  summary.max_abs_psi_rad = std::max(summary.max_abs_psi_rad, std::abs(cur.psi));
  ++summary.steps;

  // ---- sensors due in (t − dt, t]
  SampleHaptic(t);
  SampleOthers(t);
  return true;
}

void Simulator::Impl::SampleHaptic(double t) {
  while (t_haptic <= t) {
    Snapshot s = Lerp(prev, cur, (t_haptic - prev.t) / dt);
    // The contact at the instant: between steps the constraint is not
    // linear in time, so it is re-solved for the interpolated base (from
    // the contact of the step before, as the step itself does).
    RodContact at;
    bool solved = false;
    if (wall && (prev.contact || cur.contact)) {
      const RodBase rb{PoseOf(s) * p_BA, s.eta[2] + s.theta};
      at = contact_model.Resolve(rb, s.psi, contact_prev);
      if (!at.unresolved && !at.in_contact() && prev.contact && cur.contact) {
        // Both steps around the instant are in contact: the interpolated
        // rod lies on the surface, within the solver's tolerance on either
        // side of it. The contact holds; interpolate the two steps' (the
        // chord of the surface over a step is within 1e-7 m of it).
        const double w = std::clamp((t_haptic - prev.t) / dt, 0.0, 1.0);
        at = contact_cur;
        at.psi = (1 - w) * contact_prev.psi + w * contact_cur.psi;
        at.gamma = (1 - w) * contact_prev.gamma + w * contact_cur.gamma;
        at.p_WC = (1 - w) * contact_prev.p_WC + w * contact_cur.p_WC;
        at.p_WT = (1 - w) * contact_prev.p_WT + w * contact_cur.p_WT;
        at.force_A = (1 - w) * contact_prev.force_A + w * contact_cur.force_A;
        at.chi = (1 - w) * contact_prev.chi + w * contact_cur.chi;
        at.force_z = (1 - w) * contact_prev.force_z + w * contact_cur.force_z;
        at.moment_x = (1 - w) * contact_prev.moment_x + w * contact_cur.moment_x;
        at.moment_y = (1 - w) * contact_prev.moment_y + w * contact_cur.moment_y;
      }
      solved = !at.unresolved;
      if (solved) {
        s.contact = at.in_contact();
        s.psi = at.psi;
        s.p_WT = at.p_WT;
      }
    }
    if (solved && s.contact)
      s.gamma = at.gamma;
    else if (!rod.modal() || s.contact)
      s.gamma = statics.MomentFromDeflection(s.psi);
    // else: the modal rod's Γ, interpolated.
    // The wrench the rod applies to the sensor, in A.
    Vector6d w_A = Vector6d::Zero();
    w_A[5] = s.gamma;
    if (solved && s.contact) {
      w_A[0] = at.force_A.x();
      w_A[1] = at.force_A.y();
      // Out of the sweep plane (a tilted wall): Fz, Mx, My.
      w_A[2] = at.force_z;
      w_A[3] = at.moment_x;
      w_A[4] = at.moment_y;
    } else {
      w_A[0] = -s.gamma / sys.rod.length_m * std::sin(s.psi);
      w_A[1] = s.gamma / sys.rod.length_m * std::cos(s.psi);
    }
    Vector6d w_S = R_SA6 * w_A + ft_offset;
    if (fx.ft_bias_drift.enabled) {
      w_S[5] += fx.ft_bias_drift.value * s.t;
      w_S[1] += fx.ft_bias_drift.value / sys.rod.length_m * s.t;
    }
    for (int i = 0; i < 6; ++i) w_S[i] += ft.noise_std[i] * N01(rng_haptic);
    bool saturated = false;
    for (int i = 0; i < 6; ++i) {
      if (std::abs(w_S[i]) >= ft.range[i]) saturated = true;
      w_S[i] = std::clamp(w_S[i], -ft.range[i], ft.range[i]);
    }
    if (saturated) ++summary.saturated_frames;
    const Vector6d v = volts_from_wrench * w_S;
    std::array<double, 6> volts;
    for (int i = 0; i < 6; ++i) volts[i] = v[i];
    const int ticks1 =
        sensors::AngleToTicks(s.theta_servo, sys.motor.zero_ticks + encoder_offset_ticks,
                              sys.motor.ticks_per_rev);
    sensors::EncodeHapticFrame(volts, ticks1, sys.motor.zero_ticks, false, limits, frame);
    const int64_t stamp = ToNs(s.t + haptic_latency);
    AntennaTruth truth;
    truth.theta_rad = s.theta;
    truth.psi_rad = s.psi;
    truth.gamma_N_m = s.gamma;
    truth.contact = s.contact;
    truth.p_WT = s.p_WT;
    if (s.contact && wall) {
      if (solved)
        truth.p_WC = at.p_WC;
      else
        wall->SignedDistance(s.p_WT, &truth.p_WC);
    }
    for (SimulationListener* l : listeners) l->OnHaptic(stamp, frame, truth);
    psi_measured = (s.gamma + ft.noise_std[5] * N01(rng_haptic)) / statics.stiffness();
    ++summary.haptic_frames;
    if (s.contact) ++summary.contact_frames;
    const double jitter = sc.sensors.haptic_jitter_std_s * N01(rng_haptic);
    t_haptic +=
        std::clamp(haptic_period + jitter, 0.5 * haptic_period, 1.5 * haptic_period);
  }
}

void Simulator::Impl::SampleOthers(double t) {
  while (t_cmd <= t) {
    const int ticks =
        sensors::AngleToTicks(theta_ref, sys.motor.zero_ticks, sys.motor.ticks_per_rev);
    for (SimulationListener* l : listeners)
      l->OnMotorCommand(ToNs(t_cmd), ticks, sys.motor.zero_ticks);
    t_cmd = static_cast<double>(++n_cmd) * cmd_period;
  }
  while (t_mocap <= t) {
    const Snapshot s = Lerp(prev, cur, std::clamp((t_mocap - prev.t) / dt, 0.0, 1.0));
    const Eigen::Isometry3d X_WB = PoseOf(s);
    for (SimulationListener* l : listeners) l->OnTruePose(ToNs(t_mocap), X_WB);
    if (!bench) {
      if (InIntervals(t_mocap, sc.sensors.mocap_dropouts)) {
        ++summary.mocap_dropped;
      } else {
        const config::MocapConfig& mc = sys.sensors.mocap;
        const Eigen::Vector3d p_WM =
            X_WB * p_BM + mc.noise_std_m * Eigen::Vector3d(N01(rng_mocap), N01(rng_mocap),
                                                           N01(rng_mocap));
        const Eigen::Quaterniond q_WM =
            (Eigen::Quaterniond(X_WB.linear()) *
             common::so3::Exp<double>(mc.noise_std_rad * Eigen::Vector3d(N01(rng_mocap),
                                                                         N01(rng_mocap),
                                                                         N01(rng_mocap))))
                .normalized();
        for (SimulationListener* l : listeners)
          l->OnMocap(ToNs(t_mocap + mc.latency_s), p_WM, q_WM);
        ++summary.mocap_samples;
      }
    }
    t_mocap = static_cast<double>(++n_mocap) * mocap_period;
  }
  if (!bench && sc.sensors.write_imu) {
    while (t_imu <= t) {
      const Snapshot s = Lerp(prev, cur, std::clamp((t_imu - prev.t) / dt, 0.0, 1.0));
      const config::ImuConfig& ic = sys.sensors.imu;
      const double sq = std::sqrt(imu_period);
      for (int i = 0; i < 3; ++i) {
        gyro_bias[i] += ic.gyro_bias_walk_rad_s2 * sq * N01(rng_imu);
        accel_bias[i] += ic.accel_bias_walk_m_s3 * sq * N01(rng_imu);
      }
      const Eigen::Vector3d w_B(0, 0, s.nu[2]);
      const Eigen::Vector3d a_B(s.nu_dot[0] - s.nu[2] * s.nu[1],
                                s.nu_dot[1] + s.nu[2] * s.nu[0], s.z_ddot + kGravity);
      Eigen::Vector3d wn, an;
      for (int i = 0; i < 3; ++i) {
        wn[i] = w_B[i] + gyro_bias[i] + ic.gyro_noise_std_rad_s * N01(rng_imu);
        an[i] = a_B[i] + accel_bias[i] + ic.accel_noise_std_m_s2 * N01(rng_imu);
      }
      for (SimulationListener* l : listeners) l->OnImu(ToNs(t_imu), wn, an);
      ++summary.imu_samples;
      t_imu = static_cast<double>(++n_imu) * imu_period;
    }
  }
  if (!bench && sc.sensors.write_depth) {
    while (t_depth <= t) {
      const Snapshot s = Lerp(prev, cur, std::clamp((t_depth - prev.t) / dt, 0.0, 1.0));
      const double d = -s.z + std::sqrt(sys.sensors.depth.variance_m2) * N01(rng_depth);
      for (SimulationListener* l : listeners) l->OnDepth(ToNs(t_depth), d);
      ++summary.depth_samples;
      t_depth = static_cast<double>(++n_depth) * depth_period;
    }
  }
}

// ---------------------------------------------------------------- Simulator

std::unique_ptr<Simulator> Simulator::Create(const Scenario& scenario,
                                             const config::SystemConfig& system,
                                             const std::string& scenario_dir,
                                             std::string* error) {
  std::unique_ptr<geometry::Wall> wall;
  if (scenario.has_wall) {
    std::string e;
    wall = geometry::MakeWall(scenario.wall, scenario_dir, &e);
    if (!wall) {
      *error = "wall: " + e;
      return nullptr;
    }
  }
  auto impl = std::make_unique<Impl>(scenario, system, std::move(wall));
  if (!impl->reference.error().empty()) {
    *error = "motor: " + impl->reference.error();
    return nullptr;
  }
  impl->Start();
  return std::unique_ptr<Simulator>(new Simulator(std::move(impl)));
}

Simulator::Simulator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Simulator::~Simulator() = default;

void Simulator::AddListener(SimulationListener* listener) {
  impl_->listeners.push_back(listener);
}
bool Simulator::externally_commanded() const { return impl_->commanded; }
void Simulator::SetCommand(const ExternalCommand& command) { impl_->command = command; }
double Simulator::initial_theta_ref_rad() const {
  return impl_->reference.InitialAngle();
}
bool Simulator::Step() { return impl_->Step(); }
double Simulator::time_s() const { return impl_->k * impl_->dt; }
int64_t Simulator::steps_done() const { return impl_->k; }
int64_t Simulator::steps_total() const { return impl_->steps; }
const std::string& Simulator::error() const { return impl_->error; }
const SimulationSummary& Simulator::summary() const { return impl_->summary; }
const Scenario& Simulator::scenario() const { return impl_->sc; }
const config::SystemConfig& Simulator::system() const { return impl_->sys; }
const geometry::Wall* Simulator::wall() const { return impl_->wall.get(); }

}  // namespace feeler::sim
