#include "feeler/sim/simulator.h"

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <random>
#include <sstream>

#include "config/yaml_archive.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/control/wall_follower.h"
#include "feeler/ident/excitation.h"
#include "feeler/io/csv_writer.h"
#include "feeler/io/log_directory.h"
#include "feeler/model/modal.h"
#include "feeler/model/motor.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/model/rov.h"
#include "feeler/sensors/encoder.h"
#include "feeler/sensors/haptic_decoder.h"
#include "feeler/sensors/haptic_frame.h"
#include "feeler/sim/ply_io.h"
#include "feeler/sim/rod_contact.h"

namespace feeler::sim {
namespace fs = std::filesystem;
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

// Motor-1 reference generator.
class MotorReference {
 public:
  MotorReference(const MotorPattern& p, double start_s, double duration_s)
      : p_(p), start_s_(start_s) {
    if (p.type == "chirp") {
      ident::ChirpOptions o;
      o.sweep = p.chirp_sweep == "linear" ? ident::ChirpOptions::Sweep::kLinear
                                          : ident::ChirpOptions::Sweep::kLogarithmic;
      o.amplitude_rad = p.chirp_amplitude_rad;
      o.start_hz = p.chirp_start_hz;
      o.end_hz = p.chirp_end_hz;
      o.duration_s = std::max(0.1, duration_s - start_s - 0.5);
      o.offset_rad = p.offset_rad;
      std::string e;
      auto c = ident::Chirp::Create(o, &e);
      if (c) chirp_ = std::make_unique<ident::Chirp>(*c);
      error_ = e;
    } else if (p.type == "aprbs") {
      ident::AprbsOptions o;
      o.min_level_rad = p.aprbs_min_level_rad + p.offset_rad;
      o.max_level_rad = p.aprbs_max_level_rad + p.offset_rad;
      o.min_hold_s = p.aprbs_min_hold_s;
      o.max_hold_s = p.aprbs_max_hold_s;
      o.duration_s = std::max(0.1, duration_s - start_s);
      std::string e;
      auto a = ident::Aprbs::Create(o, &e);
      if (a) aprbs_ = std::make_unique<ident::Aprbs>(*a);
      error_ = e;
    }
    theta_ = InitialAngle();
  }
  const std::string& error() const { return error_; }

  double InitialAngle() const {
    if (p_.type == "sweep" || p_.type == "hold") return p_.max_angle_rad;
    if (p_.type == "fixed") return p_.fixed_angle_rad;
    return p_.offset_rad;
  }

  // θ* at time t; `psi_measured` feeds the hold regulator.
  double Value(double t, double dt, double psi_measured) {
    const double tau = t - start_s_;
    if (tau < 0) return InitialAngle();
    if (p_.type == "fixed") return p_.fixed_angle_rad;
    if (p_.type == "chirp") return chirp_ ? chirp_->Value(tau) : p_.offset_rad;
    if (p_.type == "aprbs") return aprbs_ ? aprbs_->Value(tau) : p_.offset_rad;
    const double span = p_.max_angle_rad - p_.min_angle_rad;
    if (p_.type == "sweep") {
      // Triangle from max down to min and back, at speed.
      const double period = 2.0 * span / p_.speed_rad_s;
      const double ph = std::fmod(tau, period) / period;
      return ph < 0.5 ? p_.max_angle_rad - 2.0 * ph * span
                      : p_.min_angle_rad + (2.0 * ph - 1.0) * span;
    }
    // hold: approach towards min until touching, then regulate |ψ|.
    if (!holding_ && std::abs(psi_measured) > 0.5 * std::abs(p_.psi_target_rad))
      holding_ = true;
    if (!holding_) {
      theta_ = std::max(p_.min_angle_rad, theta_ - p_.speed_rad_s * dt);
    } else {
      const double err = std::abs(p_.psi_target_rad) - std::abs(psi_measured);
      const double rate =
          std::clamp(p_.hold_gain_per_s * err, -p_.speed_rad_s, p_.speed_rad_s);
      theta_ = std::clamp(theta_ - rate * dt, p_.min_angle_rad, p_.max_angle_rad);
    }
    return theta_;
  }

 private:
  MotorPattern p_;
  double start_s_;
  std::unique_ptr<ident::Chirp> chirp_;
  std::unique_ptr<ident::Aprbs> aprbs_;
  std::string error_;
  double theta_ = 0.0;
  bool holding_ = false;
};

// The truth rod: the single-mode lumped model, or with the higher_modes
// effect the modal model (its chord angle and base moment) for the free rod.
// In contact the state follows the contact solve (the modal model through
// StepConstrained at the load point, so that it leaves the contact with a
// consistent shape).
class TruthRod {
 public:
  TruthRod(const config::SystemConfig& sys, const config::TipConfig& tip,
           const config::ModelEffects& fx)
      : single_(sys.rod, tip, fx, sys.fluid_density()) {
    if (fx.higher_modes.enabled) {
      modal_.emplace(sys.rod, tip, fx, sys.fluid_density());
      model::ModalRodDynamics unit = *modal_;
      unit.SetStaticTipLoad(1.0);
      tip_per_newton_ = unit.Deflection(single_.statics().length());
    }
  }
  const model::RodStatics& statics() const { return single_.statics(); }
  bool modal() const { return modal_.has_value(); }
  double psi() const { return modal_ ? modal_->ChordAngle() : single_.psi(); }
  /// Γ of the free rod.
  double FreeMoment() const {
    return modal_ ? modal_->BaseMoment() : single_.BaseMoment();
  }
  void Reset() {
    single_.Reset();
    if (modal_) modal_->Reset();
  }
  /// Keeps the state before a step (for Constrain / Restore).
  void Save() {
    psi_saved_ = single_.psi();
    if (modal_) modal_saved_ = *modal_;
  }
  void Restore() {
    single_.SetState(psi_saved_, 0.0);
    if (modal_) *modal_ = *modal_saved_;
  }
  void Step(double dt, const model::RodBaseMotion& base) {
    if (modal_)
      modal_->Step(dt, base);
    else
      single_.Step(dt, base);
  }
  /// A finger holds the tip at the chord ψ (static shape).
  void Hold(double psi, double psi_dot) {
    single_.SetState(psi, psi_dot);
    if (modal_)
      modal_->SetStaticTipLoad(statics().length() * std::tan(psi) / tip_per_newton_);
  }
  /// The step from the saved state with the contact `c` holding the rod.
  void Constrain(double dt, const model::RodBaseMotion& base, const RodContact& c) {
    single_.SetState(c.psi, (c.psi - psi_saved_) / dt);
    if (modal_) {
      *modal_ = *modal_saved_;
      const double a = c.load_distance;
      const double y_a = c.kind == ContactKind::kShaft
                             ? c.shaft_deflection
                             : statics().length() * std::tan(c.psi);
      modal_->StepConstrained(dt, base, a, y_a, (y_a - modal_->Deflection(a)) / dt);
    }
  }

 private:
  model::RodDynamics single_;
  std::optional<model::ModalRodDynamics> modal_;
  std::optional<model::ModalRodDynamics> modal_saved_;
  double tip_per_newton_ = 1.0;
  double psi_saved_ = 0.0;
};

Eigen::Quaterniond SmallRotation(const Eigen::Vector3d& v) {
  const double a = v.norm();
  if (a < 1e-15) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, v / a));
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

bool Simulate(const Scenario& sc, const config::SystemConfig& system_in,
              const SimulationOptions& options, SimulationSummary* summary) {
  *summary = SimulationSummary();
  const auto wall_start = std::chrono::steady_clock::now();
  std::string error;
  config::SystemConfig sys = system_in;
  sys.medium = sc.medium;
  const bool bench = sc.setup == "bench";

  // ---- the truth model
  const SimEffects& fx = sc.effects;
  config::TipConfig tip = sys.tip;
  if (!fx.model.tip_sphere_radius.enabled)
    tip.radius_m = 0.0;
  else if (fx.model.tip_sphere_radius.value > 0)
    tip.radius_m = fx.model.tip_sphere_radius.value;
  TruthRod rod(sys, tip, fx.model);
  const model::RodStatics& statics = rod.statics();
  const double dt = 1.0 / sc.physics_rate_hz;
  model::MotorModel motor(sys.motor, fx.model, dt);
  model::RovModel rov(sys.rov, sys.joint);

  std::unique_ptr<Wall> wall;
  if (sc.has_wall) {
    wall = MakeWall(sc.wall, options.scenario_dir, &error);
    if (!wall) {
      summary->error = "wall: " + error;
      return false;
    }
  }
  const RodContactModel contact_model(wall.get(), &statics, sys.rod, fx.model);
  RodContact contact_prev, contact_cur;  // The contact after the last step, and now.

  MotorReference reference(sc.motor, bench ? 2.0 : 1.5, sc.duration_s);
  if (!reference.error().empty()) {
    summary->error = "motor: " + reference.error();
    return false;
  }

  // ---- output
  std::error_code ec;
  fs::create_directories(options.output_dir, ec);
  if (options.write_truth) fs::create_directories(options.output_dir + "/truth", ec);
  if (ec) {
    summary->error = options.output_dir + ": cannot create (" + ec.message() + ")";
    return false;
  }
  const std::string out = options.output_dir + "/";
  io::CsvWriter haptic_csv, cmd_csv, mocap_csv, imu_csv, depth_csv, truth_pose,
      truth_antenna;
  std::string open_error;
  bool ok = haptic_csv.Open(out + "haptic.csv", "stamp_ns,data", &open_error) &&
            cmd_csv.Open(out + "motor_cmd.csv", "stamp_ns,ticks1,ticks2", &open_error);
  if (!bench) {
    ok = ok &&
         mocap_csv.Open(out + "mocap.csv", "stamp_ns,x,y,z,qx,qy,qz,qw", &open_error);
    if (sc.sensors.write_imu)
      ok = ok && imu_csv.Open(out + "imu.csv", "stamp_ns,wx,wy,wz,ax,ay,az", &open_error);
    if (sc.sensors.write_depth)
      ok = ok && depth_csv.Open(out + "depth.csv", "stamp_ns,depth_m", &open_error);
  } else {
    for (const char* f : {"mocap.csv", "imu.csv", "depth.csv"}) fs::remove(out + f, ec);
  }
  if (options.write_truth) {
    ok = ok &&
         truth_pose.Open(out + "truth/pose.csv", "stamp_ns,x,y,z,qx,qy,qz,qw",
                         &open_error) &&
         truth_antenna.Open(out + "truth/antenna.csv",
                            "stamp_ns,theta,psi,gamma,contact,cx,cy,cz,tx,ty,tz",
                            &open_error);
  }
  if (!ok) {
    summary->error = open_error;
    return false;
  }
  {
    io::LogInfo info;
    info.setup = sc.setup;
    info.medium = sc.medium;
    info.config = options.config_name;
    info.description = "simulated: " + sc.name + (sc.description.empty() ? "" : " - ") +
                       sc.description + " (seed " + std::to_string(sc.seed) + ")";
    if (!io::WriteLogInfo(options.output_dir, info, &error)) {
      summary->error = error;
      return false;
    }
  }

  // ---- random streams, one per sensor so that changing one leaves the others.
  std::mt19937_64 rng_haptic(static_cast<uint64_t>(sc.seed) * 7919 + 1);
  std::mt19937_64 rng_mocap(static_cast<uint64_t>(sc.seed) * 7919 + 2);
  std::mt19937_64 rng_imu(static_cast<uint64_t>(sc.seed) * 7919 + 3);
  std::mt19937_64 rng_depth(static_cast<uint64_t>(sc.seed) * 7919 + 4);
  std::normal_distribution<double> N01(0.0, 1.0);

  // FT sensor: a constant zero offset per log plus noise at the datasheet level.
  const config::FtSensorConfig& ft = sys.sensors.ft;
  Vector6d ft_offset;
  for (int i = 0; i < 6; ++i) ft_offset[i] = 5.0 * ft.noise_std[i] * N01(rng_haptic);
  const Eigen::Matrix<double, 6, 6> volts_from_wrench = ft.calibration.inverse();
  Eigen::Matrix<double, 6, 6> R_SA6 = Eigen::Matrix<double, 6, 6>::Zero();
  R_SA6.topLeftCorner<3, 3>() = ft.mounting.transpose();
  R_SA6.bottomRightCorner<3, 3>() = ft.mounting.transpose();
  sensors::FrameLimits limits{ft.adc_range_v, ft.ticks_min, ft.ticks_max};
  const int encoder_offset_ticks =
      fx.encoder_offset.enabled ? static_cast<int>(std::lround(fx.encoder_offset.value))
                                : 0;
  const double haptic_latency =
      ft.latency_s + (fx.time_offset.enabled ? fx.time_offset.value : 0.0);
  const Eigen::Vector3d p_BM =
      fx.mocap_lever_arm.enabled ? fx.lever_arm_m : sys.sensors.mocap.p_BM_m;

  // ---- initial state
  model::RovState s0;
  s0.eta = Eigen::Vector3d(sc.start.x_m, sc.start.y_m, sc.start.yaw_rad);
  s0.z = -sc.start.depth_m;
  rov.Reset(s0);
  motor.Reset(reference.InitialAngle());
  rod.Reset();
  const Eigen::Vector3d p_BA = rov.p_BA();

  auto snapshot_now = [&](double t, const RodContact* c) {
    Snapshot s;
    s.t = t;
    s.eta = rov.state().eta;
    s.z = rov.state().z;
    s.nu = rov.state().nu;
    s.nu_dot = rov.nu_dot();
    s.theta_servo = motor.theta();
    s.theta = motor.output_angle();
    s.contact = c && c->in_contact();
    s.psi = s.contact ? c->psi : rod.psi();
    s.gamma = s.contact ? c->gamma : rod.FreeMoment();
    const Eigen::Isometry3d X_WB = PoseOf(s);
    const Eigen::Vector3d p_AT = statics.TipPositionInA(s.psi);
    s.p_WT =
        s.contact
            ? c->p_WT
            : Eigen::Vector3d(
                  X_WB *
                  (p_BA + Eigen::AngleAxisd(s.theta, Eigen::Vector3d::UnitZ()) * p_AT));
    return s;
  };

  Snapshot prev = snapshot_now(0.0, nullptr), cur = prev;
  double z_prev = s0.z;
  double theta_out_prev = motor.output_angle(), theta_out_dot_prev = 0.0;
  double psi_measured = 0.0;  // What the hold regulator sees (noisy Γ / c).
  Eigen::Vector3d f_B_antenna = Eigen::Vector3d::Zero();
  double m_z_antenna = 0.0;
  size_t waypoint = 0;

  // Sensor schedules (true sampling instants).
  const double haptic_period = 1.0 / ft.rate_hz;
  double t_haptic = 0.5 * haptic_period;
  const double mocap_period = 1.0 / sys.sensors.mocap.rate_hz;
  double t_mocap = 0.0;
  const double imu_period = 1.0 / sys.sensors.imu.rate_hz;
  double t_imu = 0.0;
  const double depth_period = 1.0 / sys.sensors.depth.rate_hz;
  double t_depth = 0.0;
  const double cmd_period = 1.0 / sc.motor.command_rate_hz;
  double t_cmd = 0.0;
  // Regular instants as index × period (no drift from repeated addition).
  int64_t n_mocap = 0, n_imu = 0, n_depth = 0, n_cmd = 0;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero(),
                  accel_bias = Eigen::Vector3d::Zero();

  const int64_t steps = static_cast<int64_t>(std::ceil(sc.duration_s / dt));
  double theta_ref = reference.InitialAngle();

  // Closed-loop wall following: the controller sees what a real one would,
  // the decoded frames and the latest motion-capture pose.
  const bool follow = !bench && sc.motion.type == "wall_follow";
  std::unique_ptr<sensors::HapticDecoder> follow_decoder;
  std::unique_ptr<contact::ContactEstimator> follow_estimator;
  std::unique_ptr<control::WallFollower> follower;
  std::unique_ptr<contact::PoseBuffer> follow_poses;  // the latest mocap, as received
  if (follow) {
    follow_decoder = std::make_unique<sensors::HapticDecoder>(
        sensors::HapticDecoder::Options::FromConfig(sys));
    follow_estimator = std::make_unique<contact::ContactEstimator>(sys);
    follower = std::make_unique<control::WallFollower>(sc.motion.wall_follow, theta_ref);
    contact::PoseBuffer::Options po = contact::PoseBuffer::Options::FromConfig(sys);
    po.half_window_s = 0.0;  // online: the newest pose, no smoothing window
    follow_poses = std::make_unique<contact::PoseBuffer>(po);
  }
  char frame[sensors::kHapticFrameLength + 1];
  frame[sensors::kHapticFrameLength] = '\0';

  for (int64_t k = 1; k <= steps; ++k) {
    const double t = k * dt;
    // ---- motion reference → thrust
    model::RovInput in;
    in.f_B_antenna = f_B_antenna;
    in.m_z_antenna = m_z_antenna;
    double depth_ref = sc.start.depth_m;
    for (const auto& p : sc.depth.passes)
      if (t >= p[0]) depth_ref = p[1];
    if (!bench) {
      const model::RovState& st = rov.state();
      Eigen::Vector3d nu_ref = Eigen::Vector3d::Zero();
      if (follow) {
        nu_ref = follower->command().nu_ref_B;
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

    // ---- motor
    theta_ref =
        follow ? follower->command().theta_ref : reference.Value(t, dt, psi_measured);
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
      const Eigen::Isometry3d X_WB = PoseOf(snapshot_now(t, nullptr));
      const RodBase rb{X_WB * p_BA, st.eta[2] + theta_out};
      contact_cur = contact_model.Resolve(rb, rod.psi(), contact_prev);
      if (contact_cur.unresolved) {
        // No deflection below 1.4 rad keeps the tip out: the rod meets the
        // surface head-on (it would buckle or slip sideways, which a single
        // bending mode cannot do). Hold the last deflection and count it.
        ++summary->unresolved_contacts;
        rod.Restore();
        contact_cur.psi = psi_before;
      } else if (contact_cur.in_contact()) {
        rod.Constrain(dt, base, contact_cur);
      }
    }
    const bool contact = contact_cur.in_contact();
    if (!std::isfinite(rod.psi())) {
      summary->error = "the rod state became non-finite at t = " + std::to_string(t) +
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
    cur = snapshot_now(t, &contact_cur);
    cur.z_dot = (cur.z - z_prev) / dt;
    z_prev = cur.z;
    summary->max_abs_psi_rad = std::max(summary->max_abs_psi_rad, std::abs(cur.psi));
    ++summary->steps;

    // ---- sensors due in (t − dt, t]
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
      if (saturated) ++summary->saturated_frames;
      const Vector6d v = volts_from_wrench * w_S;
      std::array<double, 6> volts;
      for (int i = 0; i < 6; ++i) volts[i] = v[i];
      const int ticks1 = sensors::AngleToTicks(
          s.theta_servo, sys.motor.zero_ticks + encoder_offset_ticks,
          sys.motor.ticks_per_rev);
      sensors::EncodeHapticFrame(volts, ticks1, sys.motor.zero_ticks, false, limits,
                                 frame);
      const int64_t stamp = ToNs(s.t + haptic_latency);
      haptic_csv.Int(stamp).Text(frame).EndRow();
      if (follow) {
        follow_decoder->Push(stamp, frame);
        sensors::HapticSample sample;
        while (follow_decoder->Pop(&sample)) {
          contact::PoseEstimate pose;
          const bool has_pose = follow_poses->Query(follow_poses->newest_ns(), &pose) ==
                                contact::PoseBuffer::Status::kOk;
          const contact::ContactState& cs =
              has_pose ? follow_estimator->Update(sample, pose)
                       : follow_estimator->UpdateWithoutPose(sample);
          follower->Update(cs, has_pose ? pose.yaw() : sc.start.yaw_rad, haptic_period);
        }
      }
      psi_measured = (s.gamma + ft.noise_std[5] * N01(rng_haptic)) / statics.stiffness();
      if (options.write_truth) {
        Eigen::Vector3d c = Eigen::Vector3d::Constant(NAN);
        if (s.contact && wall) {
          if (solved)
            c = at.p_WC;
          else
            wall->SignedDistance(s.p_WT, &c);
        }
        truth_antenna.Int(stamp).General(s.theta, 10).General(s.psi, 10);
        truth_antenna.General(s.gamma, 10).Int(s.contact ? 1 : 0);
        for (int i = 0; i < 3; ++i) truth_antenna.General(c[i], 10);
        for (int i = 0; i < 3; ++i) truth_antenna.General(s.p_WT[i], 10);
        truth_antenna.EndRow();
      }
      ++summary->haptic_frames;
      if (s.contact) ++summary->contact_frames;
      const double jitter = sc.sensors.haptic_jitter_std_s * N01(rng_haptic);
      t_haptic +=
          std::clamp(haptic_period + jitter, 0.5 * haptic_period, 1.5 * haptic_period);
    }
    while (t_cmd <= t) {
      const int ticks =
          sensors::AngleToTicks(theta_ref, sys.motor.zero_ticks, sys.motor.ticks_per_rev);
      cmd_csv.Int(ToNs(t_cmd)).Int(ticks).Int(sys.motor.zero_ticks).EndRow();
      t_cmd = static_cast<double>(++n_cmd) * cmd_period;
    }
    while (t_mocap <= t) {
      const Snapshot s = Lerp(prev, cur, std::clamp((t_mocap - prev.t) / dt, 0.0, 1.0));
      const Eigen::Isometry3d X_WB = PoseOf(s);
      if (options.write_truth) {
        const Eigen::Quaterniond q(X_WB.linear());
        truth_pose.Int(ToNs(t_mocap));
        for (int i = 0; i < 3; ++i) truth_pose.General(X_WB.translation()[i], 10);
        for (int i = 0; i < 4; ++i) truth_pose.General(q.coeffs()[i], 10);  // x y z w
        truth_pose.EndRow();
      }
      if (!bench) {
        if (InIntervals(t_mocap, sc.sensors.mocap_dropouts)) {
          ++summary->mocap_dropped;
        } else {
          const config::MocapConfig& mc = sys.sensors.mocap;
          const Eigen::Vector3d p_WM =
              X_WB * p_BM + mc.noise_std_m * Eigen::Vector3d(N01(rng_mocap),
                                                             N01(rng_mocap),
                                                             N01(rng_mocap));
          const Eigen::Quaterniond q_WM =
              (Eigen::Quaterniond(X_WB.linear()) *
               SmallRotation(mc.noise_std_rad * Eigen::Vector3d(N01(rng_mocap),
                                                                N01(rng_mocap),
                                                                N01(rng_mocap))))
                  .normalized();
          mocap_csv.Int(ToNs(t_mocap + mc.latency_s));
          for (int i = 0; i < 3; ++i) mocap_csv.Fixed(p_WM[i], 9);
          for (int i = 0; i < 4; ++i) mocap_csv.Fixed(q_WM.coeffs()[i], 9);  // x y z w
          mocap_csv.EndRow();
          ++summary->mocap_samples;
          if (follow) follow_poses->Push(ToNs(t_mocap + mc.latency_s), p_WM, q_WM);
        }
      }
      t_mocap = static_cast<double>(++n_mocap) * mocap_period;
    }
    if (!bench && imu_csv.is_open()) {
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
                                  s.nu_dot[1] + s.nu[2] * s.nu[0], kGravity);
        Eigen::Vector3d wn, an;
        for (int i = 0; i < 3; ++i) {
          wn[i] = w_B[i] + gyro_bias[i] + ic.gyro_noise_std_rad_s * N01(rng_imu);
          an[i] = a_B[i] + accel_bias[i] + ic.accel_noise_std_m_s2 * N01(rng_imu);
        }
        imu_csv.Int(ToNs(t_imu));
        for (int i = 0; i < 3; ++i) imu_csv.General(wn[i], 7);
        for (int i = 0; i < 3; ++i) imu_csv.General(an[i], 7);
        imu_csv.EndRow();
        ++summary->imu_samples;
        t_imu = static_cast<double>(++n_imu) * imu_period;
      }
    }
    if (!bench && depth_csv.is_open()) {
      while (t_depth <= t) {
        const Snapshot s = Lerp(prev, cur, std::clamp((t_depth - prev.t) / dt, 0.0, 1.0));
        const double d = -s.z + std::sqrt(sys.sensors.depth.variance_m2) * N01(rng_depth);
        depth_csv.Int(ToNs(t_depth)).Fixed(d, 6).EndRow();
        ++summary->depth_samples;
        t_depth = static_cast<double>(++n_depth) * depth_period;
      }
    }
    if (options.progress && (k & 0x3FFF) == 0) options.progress(double(k) / steps);
  }
  if (options.progress) options.progress(1.0);
  for (io::CsvWriter* w : {&haptic_csv, &cmd_csv, &mocap_csv, &imu_csv, &depth_csv,
                           &truth_pose, &truth_antenna}) {
    if (w->is_open() && !w->Close(&error)) {
      summary->error = error;
      return false;
    }
  }

  // ---- truth: wall and effects
  if (options.write_truth) {
    std::ofstream(out + "truth/wall.yaml") << config::WriteStruct(sc.wall);
    std::ofstream(out + "truth/effects.yaml") << config::WriteStruct(sc.effects);
    if (wall && !WritePly(out + "truth/wall.ply", wall->ToMesh(), &error)) {
      summary->error = error;
      return false;
    }
  }
  summary->simulated_s = steps * dt;
  summary->wall_clock_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start)
          .count();
  return true;
}

}  // namespace feeler::sim
