#include "feeler/contact/contact_estimator.h"

#include <ceres/jet.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <unsupported/Eigen/MatrixFunctions>

#include "feeler/common/stamp.h"
#include "feeler/model/free_rod_zero.h"
#include "feeler/model/measurement_model.h"
#include "feeler/model/rod.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sensors/encoder.h"

namespace feeler::contact {
namespace {

// dΓ/dψ (N·m/rad) of the rod law at ψ: c, or the elastica's local slope
// (Γ / (c ψ) ≈ 1 + 0.15 ψ²: 1.4 % above c at 0.3 rad). A central difference
// inside one segment of the elastica table (step 1.25 mrad).
double MomentSlope(const model::RodStatics& statics, double psi) {
  if (!statics.large_deflection()) return statics.stiffness();
  constexpr double kStep = 1e-5;  // rad
  return (statics.MomentFromDeflection(psi + kStep) -
          statics.MomentFromDeflection(psi - kStep)) /
         (2.0 * kStep);
}

using model::RotZ;

// Jerk density of the constant-acceleration filter on θ (rad²/s⁵): the servo
// reverses a 0.5 rad/s sweep in about 50 ms.
constexpr double kThetaJerkDensity = 4.0e4;
// Acceleration density of the servo's reference θ* (rad²/s³) in the filter
// that runs the servo's closed loop for the free rod's drive (SYSTEM.md §5,
// set_servo_drive): θ* is a random walk in its rate, whose steps are the
// sweep's reversals (2 V, 0.4–2 rad/s, every 2–10 s) and a commanded move's
// start and stop.
constexpr double kReferenceAccelDensity = 50.0;
// Substep of the free rod driven by the servo's loop (s): θ̈ held over each.
constexpr double kServoSubstep = 0.001;
// Acceleration density of the free-rod filter's model error (rad²/s³).
constexpr double kRodModelAccelDensity = 0.02;
// Longest substep of the free rod's RK4 (s): ω_n·dt ≈ 0.16 in water, 0.18 in
// air, where RK4's phase error per step, (ω dt)⁴/120, is below 1e-5.
constexpr double kRodSubstep = 0.005;
// Largest standard deviation of the unobserved free rod's deflection (rad).
constexpr double kMaxFreePsiStd = 0.008;
// Free samples beyond off_sigma in a row before the filter updates anyway.
constexpr int kMaxSuspectRun = 8;
// Forgetting factor of the online tilt sums per contact frame (≈ 5 frames).
constexpr double kTiltForget = 0.8;

// The chi-square (2 dof) quantile with the same tail as |N(0, 1)| > k:
// P(χ²₂ > x) = exp(−x/2) = erfc(k/√2), so x = −2 ln erfc(k/√2) (for large k
// the asymptotic ln erfc(z) ≈ −z² − ln(z√π), where erfc underflows).
double Chi2TwoDofLike(double k) {
  const double z = k / std::sqrt(2.0);
  const double tail = std::erfc(z);
  if (tail > 1e-300) return -2.0 * std::log(tail);
  return 2.0 * (z * z + std::log(z * std::sqrt(M_PI)));
}

// The error inputs of a contact point. The localiser's covariance is
// J Σ Jᵀ with J = ∂p_WC/∂(inputs) at zero error, by automatic
// differentiation in two stages joined by the chain rule at B: the rod's
// inputs through the measurement model to p_BC, and the pose's to
// p_WC = p_WB + R_WB p_BC (two small Jets cost less than one of all twelve).
enum RodInput {
  kTheta = 0,     // the motor angle θ
  kPsi = 1,       // the deflection ψ
  kNormal = 2,    // the normal's angle in the sweep plane
  kTilt = 3,      // the wall's tilt out of the sweep plane
  kDistance = 4,  // the contact distance a
  kRatio = 5,     // q = n_z / n_y, the measured out-of-plane tilt
  kRodInputs = 6
};
enum PoseInput {
  kPosition = 0,  // δp_WB (3, W)
  kRotation = 3,  // δ in R_WB Exp(δ) (3, B)
  kTime = 6,      // the pose's time offset
  kPoseInputs = 7
};
using RodJet = ceres::Jet<double, kRodInputs>;
using PoseJet = ceres::Jet<double, kPoseInputs>;

// With no force direction the wall is taken to push the rod towards its
// deflection: n_A = side (−sin ψ, cos ψ, 0), side = ±1 the deflection's sign.
template <typename T>
model::Vector3<T> NormalFromRod(const T& psi, double side) {
  using std::cos;
  using std::sin;
  return model::Vector3<T>(-sin(psi), cos(psi), T(0.0)) * side;
}

}  // namespace

// ---------------------------------------------------------------- localiser

struct ContactLocaliser::Impl {
  explicit Impl(const config::SystemConfig& c) : statics(c.rod, c.tip, c.model) {}
  model::RodStatics statics;
  double theta_var = 0.0;
  double psi_var = 0.0;
  double stiffness_rel_var = 0.0;
  double tilt_var = 0.0;
  double time_var = 0.0;
  double moment_y_var = 0.0;
};

ContactLocaliser::ContactLocaliser(const config::SystemConfig& config)
    : impl_(std::make_unique<Impl>(config)),
      p_BA_(config.joint.offset_m, 0.0, config.joint.height_m),
      moment_std_(config.sensors.ft.noise_std[5]),
      force_std_(
          std::hypot(config.sensors.ft.noise_std[0], config.sensors.ft.noise_std[1]) /
          std::sqrt(2.0)) {
  const double tick = 2.0 * M_PI / config.motor.ticks_per_rev;
  impl_->theta_var = tick * tick / 12.0;
  if (config.model.motor_backlash.enabled)
    impl_->theta_var +=
        config.model.motor_backlash.value * config.model.motor_backlash.value / 12.0;
  const double c = impl_->statics.stiffness();
  impl_->psi_var = (moment_std_ / c) * (moment_std_ / c);
  impl_->stiffness_rel_var =
      config.contact.stiffness_rel_std * config.contact.stiffness_rel_std;
  impl_->time_var = config.contact.time_offset_std_s * config.contact.time_offset_std_s;
  impl_->tilt_var = config.contact.wall_tilt_std_rad * config.contact.wall_tilt_std_rad;
  impl_->moment_y_var = config.sensors.ft.noise_std[4] * config.sensors.ft.noise_std[4];
}

OutOfPlane ContactLocaliser::TiltFromMoments(double s_gg, double s_gm, int n) const {
  OutOfPlane t;
  if (n <= 0 || !std::isfinite(s_gg) || !std::isfinite(s_gm)) return t;
  const double d = s_gg + impl_->moment_y_var;  // the prior q ~ N(0, 1)
  t.valid = true;
  t.q = s_gm / d;
  t.q_var = impl_->moment_y_var / d;
  return t;
}

ContactLocaliser::~ContactLocaliser() = default;

double ContactLocaliser::stiffness() const { return impl_->statics.stiffness(); }
double ContactLocaliser::DeflectionFromMoment(double gamma) const {
  return impl_->statics.DeflectionFromMoment(gamma);
}
double ContactLocaliser::EI() const { return impl_->statics.EI(); }
double ContactLocaliser::length() const { return impl_->statics.length(); }
double ContactLocaliser::tip_radius() const { return impl_->statics.tip_radius(); }
const model::MeasurementModel& ContactLocaliser::model() const {
  return impl_->statics.model();
}

ContactPoint ContactLocaliser::Localise(double theta, double psi,
                                        const Eigen::Vector2d& n_A_in, double normal_var,
                                        const PoseEstimate& pose, double contact_distance,
                                        double contact_distance_var) const {
  return Localise(theta, psi, n_A_in, normal_var, pose, contact_distance,
                  contact_distance_var, OutOfPlane());
}

ContactPoint ContactLocaliser::Localise(double theta, double psi,
                                        const Eigen::Vector2d& n_A_in, double normal_var,
                                        const PoseEstimate& pose, double contact_distance,
                                        double contact_distance_var,
                                        const OutOfPlane& tilt) const {
  const model::MeasurementModel& m = impl_->statics.model();
  const bool shaft = m.IsShaftContact(contact_distance);
  // Out of the plane (tip contacts): tan χ = q tan ψ, n = (n_xy, n_y q)/|·|.
  const bool out_of_plane = tilt.valid && !shaft;
  const double q = out_of_plane ? tilt.q : 0.0;
  uint32_t flags = shaft ? kShaftContact : 0u;
  const bool from_rod = n_A_in.norm() < 0.5;
  const double side = psi >= 0 ? 1.0 : -1.0;
  Eigen::Vector3d n_A;
  if (from_rod) {
    n_A = NormalFromRod(psi, side);
    flags |= kNormalFromRod;
  } else {
    n_A = Eigen::Vector3d(n_A_in.x(), n_A_in.y(), 0.0).normalized();
  }
  const Eigen::Matrix3d R_WB = pose.q_WB.toRotationMatrix();

  ContactPoint out;
  if (out_of_plane) {
    n_A.z() = n_A.y() * q;
    n_A.normalize();
    out.chi = std::atan(std::tan(psi) * q);
    out.p_WC = pose.p_WB +
               R_WB * m.PointInB(p_BA_, theta, m.TipContactPointInA(psi, out.chi, n_A));
    out.p_WT =
        pose.p_WB + R_WB * m.PointInB(p_BA_, theta, m.TipPositionInA(psi, out.chi));
  } else {
    out.p_WC =
        m.ContactPointInW(R_WB, pose.p_WB, p_BA_, theta, psi, contact_distance, n_A);
    out.p_WT = m.TipPositionInW(R_WB, pose.p_WB, p_BA_, theta, psi);
  }
  out.normal_W = R_WB * RotZ(theta) * n_A;
  out.psi = psi;
  out.contact_distance_m = shaft ? contact_distance : m.length();
  out.flags = flags;

  // The rod's inputs as Jet variables at zero error. The normal is turned
  // by α in the sweep plane and tilted by τ out of it, to first order (all
  // that the Jacobian at zero error needs): n + α z_A × n + τ z_A (the wall's
  // unobserved tilt moves the touched point by ρ τ along z_A). When it comes
  // from the rod it turns with ψ.
  using R = RodJet;
  const R theta_j(theta, kTheta), psi_j(psi, kPsi), a_j(contact_distance, kDistance);
  const R alpha(0.0, kNormal), tau(0.0, kTilt);
  model::Vector3<R> n0 =
      from_rod ? NormalFromRod(psi_j, side) : model::Vector3<R>(n_A.cast<R>());
  model::Vector3<R> p_BC_j;
  if (out_of_plane) {
    // The in-plane normal turned by α, then lifted by q + δq.
    const R q_j(q, kRatio);
    if (!from_rod) n0.z() = R(0.0);
    model::Vector3<R> n_xy(n0.x() - alpha * n0.y(), n0.y() + alpha * n0.x(), R(0.0));
    n_xy /= sqrt(n_xy.x() * n_xy.x() + n_xy.y() * n_xy.y());
    model::Vector3<R> n_j(n_xy.x(), n_xy.y(), n_xy.y() * q_j);
    n_j /= sqrt(n_j.squaredNorm());
    n_j.z() += tau;
    const R chi_j = atan(tan(psi_j) * q_j);
    p_BC_j = m.PointInB(model::Vector3<R>(p_BA_.cast<R>()), theta_j,
                        m.TipContactPointInA(psi_j, chi_j, n_j));
  } else {
    const model::Vector3<R> n_j(n0.x() - alpha * n0.y(), n0.y() + alpha * n0.x(),
                                n0.z() + tau);
    p_BC_j =
        m.ContactPointInB(model::Vector3<R>(p_BA_.cast<R>()), theta_j, psi_j, a_j, n_j);
  }
  Eigen::Matrix<double, 3, kRodInputs> J_BC;
  Eigen::Vector3d p_BC;
  for (int i = 0; i < 3; ++i) {
    J_BC.row(i) = p_BC_j(i).v.transpose();
    p_BC(i) = p_BC_j(i).a;
  }
  const Eigen::Matrix<double, 3, kRodInputs> J_rod = R_WB * J_BC;

  // The pose's errors, to first order (all that the Jacobian at zero error
  // needs): R_WB (I + [δ]×), and for a time offset Δt the pose moved along
  // its motion, p_WB + v Δt and the attitude turned by ω Δt (the contact
  // point's velocity).
  using P = PoseJet;
  model::Vector3<P> dp, dr;
  for (int i = 0; i < 3; ++i) {
    dp(i) = P(0.0, kPosition + i);
    dr(i) = P(0.0, kRotation + i);
  }
  const P dt(0.0, kTime);
  const model::Vector3<P> p_BC_p = p_BC.cast<P>();
  const model::Vector3<P> r = R_WB * (p_BC_p + dr.cross(p_BC_p));
  const model::Vector3<P> p_WC = pose.p_WB.cast<P>() + dp + pose.v_WB.cast<P>() * dt + r +
                                 (pose.w_WB.cast<P>() * dt).cross(r);
  Eigen::Matrix<double, 3, kPoseInputs> J_pose;
  for (int i = 0; i < 3; ++i) J_pose.row(i) = p_WC(i).v.transpose();

  // Σ is block diagonal: the pose's position and attitude blocks, and one
  // variance per scalar input.
  const auto J_p = J_pose.middleCols<3>(kPosition);
  const auto J_r = J_pose.middleCols<3>(kRotation);
  const double psi_var = impl_->psi_var + psi * psi * impl_->stiffness_rel_var;
  out.cov_W =
      J_p * pose.cov_p * J_p.transpose() + J_r * pose.cov_rot * J_r.transpose() +
      impl_->time_var * J_pose.col(kTime) * J_pose.col(kTime).transpose() +
      impl_->theta_var * J_rod.col(kTheta) * J_rod.col(kTheta).transpose() +
      psi_var * J_rod.col(kPsi) * J_rod.col(kPsi).transpose() +
      normal_var * J_rod.col(kNormal) * J_rod.col(kNormal).transpose() +
      impl_->tilt_var * J_rod.col(kTilt) * J_rod.col(kTilt).transpose() +
      contact_distance_var * J_rod.col(kDistance) * J_rod.col(kDistance).transpose() +
      (out_of_plane ? tilt.q_var : 0.0) * J_rod.col(kRatio) *
          J_rod.col(kRatio).transpose();
  out.cov_W = 0.5 * (out.cov_W + out.cov_W.transpose());
  return out;
}

double ContactLocaliser::theta_var() const { return impl_->theta_var; }

double ContactLocaliser::NormalFromForce(const Eigen::Vector3d& force_sum_W, int n,
                                         const Eigen::Matrix3d& R_WA,
                                         Eigen::Vector2d* n_A) const {
  const Eigen::Vector3d f_A = R_WA.transpose() * force_sum_W;
  *n_A = Eigen::Vector2d(f_A.x(), f_A.y());
  const double norm = n_A->norm();
  if (n > 0 && norm > 3.0 * force_std_ * std::sqrt(n)) {
    *n_A /= norm;
    return n * force_std_ * force_std_ / (norm * norm);
  }
  n_A->setZero();
  return (M_PI / 4) * (M_PI / 4);
}

RodSample ContactLocaliser::Rod(double theta, double psi,
                                const PoseEstimate& pose) const {
  const model::MeasurementModel& m = impl_->statics.model();
  const Eigen::Matrix3d R_WB = pose.q_WB.toRotationMatrix();
  const Eigen::Matrix3d R_WA = R_WB * RotZ(theta);
  RodSample r;
  r.p_WA = pose.p_WB + R_WB * p_BA_;
  r.p_WT = m.TipPositionFromA(R_WA, r.p_WA, psi);
  r.p_W_mid = r.p_WA + R_WA * m.RodMidpointInA(psi);
  r.tip_radius_m = m.parameters().tip_radius_m;
  return r;
}

namespace {

// The antenna base's motion with the body at `pose` turning at yaw_accel
// (the planar body rates u, v, r and ṙ, SYSTEM.md §8).
model::RodBaseMotion BaseMotionOf(const PoseEstimate& pose, double yaw_accel,
                                  const Eigen::Vector3d& p_BA, double theta,
                                  double theta_dot, double theta_ddot) {
  const Eigen::Vector3d v_B = pose.q_WB.conjugate() * pose.v_WB;
  const Eigen::Vector3d nu(v_B.x(), v_B.y(), pose.w_WB.z());
  return model::MakeRodBaseMotion(pose.yaw(), nu, Eigen::Vector3d(0.0, 0.0, yaw_accel),
                                  p_BA, theta, theta_dot, theta_ddot);
}

}  // namespace

// ---------------------------------------------------------------- estimator

struct ContactEstimator::Filters {
  Filters(const config::SystemConfig& c)
      : rod(c.rod, c.tip, c.model, c.fluid_density()),
        c(rod.statics().stiffness()),
        omega(rod.natural_frequency_rad_s()),
        damping(2.0 * c.rod.damping_ratio * rod.natural_frequency_rad_s()),
        theta_dot_max(c.motor.velocity_limit_rad_s),
        // The servo's loop θ̈ = a0 (θ* − θ) − a1 θ̇ turning its top speed
        // round: at most a1 · 2 θ̇_max.
        theta_ddot_max(2.0 * c.motor.a1 * c.motor.velocity_limit_rad_s),
        chi2_on(Chi2TwoDofLike(c.contact.on_sigma)),
        chi2_off(Chi2TwoDofLike(c.contact.off_sigma)),
        moment_y_std(c.sensors.ft.noise_std[4]),
        max_angular_accel(c.sensors.mocap.max_angular_accel_rad_s2),
        zero_rod(rod),
        config(c) {
    bias_samples = std::max(1, c.decoder.bias_samples);
    const config::MotorConfig& m = c.motor;
    servo_loop = m.a0 > 0.0 && m.a1 >= 0.0 && m.b0 != 0.0 && m.steady_state_ratio > 0.0 &&
                 std::isfinite(m.a0 + m.a1 + m.b0 + m.b1 + m.steady_state_ratio);
    if (servo_loop) {
      const double g = m.steady_state_ratio * m.a0 / m.b0;
      const double b1 = m.use_zero ? m.b1 : 0.0;
      servo_A(0, 1) = 1.0;
      servo_A(2, 3) = 1.0;
      servo_A(3, 0) = g;
      servo_A(3, 2) = -m.a0;
      servo_A(3, 3) = -m.a1;
      const Eigen::RowVector4d C(0.0, 0.0, m.b0, b1);
      servo_M.row(0) = C;
      servo_M.row(1) = C * servo_A;
      servo_M.row(2) = C * servo_A * servo_A;
      servo_ratio = m.steady_state_ratio;
      servo_b0 = m.b0;
    }
  }
  model::RodDynamics rod;
  double c;
  double omega;
  double damping;
  double theta_dot_max;
  double theta_ddot_max;
  // The onset and suspect thresholds of the (Mz, My) innovation's chi-square.
  double chi2_on;
  double chi2_off;
  double moment_y_std;
  // The ROV's largest angular acceleration (SYSTEM.md §3): bounds the yaw
  // acceleration taken from differenced rates.
  double max_angular_accel;
  // θ filter: constant acceleration, (θ, θ̇, θ̈) and its covariance.
  Eigen::Vector3d th = Eigen::Vector3d::Zero();
  Eigen::Matrix3d Pth = Eigen::Matrix3d::Identity();
  // The servo's loop G(s) = (b1 s + b0)/(s² + a1 s + a0) on θ* (SYSTEM.md
  // §5): z = (θ*, θ̇*, x1, x2) with ẋ1 = x2, ẋ2 = −a0 x1 − a1 x2 + g θ*,
  // θ = b0 x1 + b1 x2; θ* a random walk in its rate. It drives the free rod
  // when `servo` (set_servo_drive).
  bool servo = false;                                 // the drive on and the loop given
  bool servo_loop = false;                            // the loop given (motor.a0, b0)
  Eigen::Matrix4d servo_A = Eigen::Matrix4d::Zero();  // continuous dynamics
  Eigen::Matrix<double, 3, 4> servo_M =
      Eigen::Matrix<double, 3, 4>::Zero();  // z → θ, θ̇, θ̈
  Eigen::Vector4d z = Eigen::Vector4d::Zero();
  Eigen::Matrix4d Pz = Eigen::Matrix4d::Identity();
  double servo_ratio = 1.0;  // steady θ / θ*
  double servo_b0 = 1.0;
  // Free-rod filter: (ψ, ψ̇) of the rod (its mean in `rod`) and the FT zero's
  // drift (b, ḃ), with their joint covariance.
  Eigen::Vector2d bias = Eigen::Vector2d::Zero();
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  // My's zero's drift (b_y, ḃ_y) and its covariance.
  Eigen::Vector2d bias_y = Eigen::Vector2d::Zero();
  Eigen::Matrix2d P_y = Eigen::Matrix2d::Zero();
  // The decoder's zero window in progress (HapticSample::zero_window): the
  // free rod run open loop over its frames (`zero_rod`, from rest at the
  // log's start), the model's moment and force there (`zero`), the window's
  // index (`zero_index`, 0: none yet) and whether it is still open.
  model::FreeRodZero zero;
  model::RodDynamics zero_rod;
  int zero_index = 0;
  bool zero_open = false;
  // The zero's share of the lateral force (Fx, Fy) in A (N), added back to
  // the measured force: the model's mean base force over the last window.
  Eigen::Vector2d zero_force = Eigen::Vector2d::Zero();
  int bias_samples = 50;
  bool started = false;
  int64_t t_prev_ns = 0;
  PoseEstimate pose;  // last pose (for the base velocity)
  bool has_pose = false;
  int64_t pose_ns = 0;       // its instant
  double yaw_accel = 0.0;    // ṙ between the last two poses (rad/s²)
  PoseEstimate pose_before;  // the pose before `pose` (the interval's start)
  bool has_pose_before = false;
  // The configuration the filters were made from (ContactEstimator::Reset
  // makes them anew).
  config::SystemConfig config;
};

ContactEstimator::ContactEstimator(const config::SystemConfig& config)
    : options_(config.contact),
      offset_ns_(static_cast<int64_t>(std::llround(
          (config.sensors.ft.latency_s + config.contact.time_offset_s) * 1e9))),
      nominal_interval_s_(1.0 / config.sensors.ft.rate_hz),
      localiser_(config),
      filters_(std::make_unique<Filters>(config)) {
  set_servo_drive(config.contact.servo_drive);
}

ContactEstimator::~ContactEstimator() = default;

void ContactEstimator::set_servo_drive(bool on) {
  Filters& f = *filters_;
  f.servo = on && f.servo_loop;
  f.started = false;
}

int64_t ContactEstimator::SampleTime(int64_t stamp_ns) const {
  return common::StampSubSaturated(stamp_ns, offset_ns_);
}

void ContactEstimator::Reset() {
  // A reset starts a new stream with a new decoder (Online::Reset): every
  // filter as constructed (the servo drive's switch kept), so that, among
  // others, the new decoder's first zero window (window 1 again) opens and b
  // starts from its free rod's share, and no gate compares the new stream's
  // first frames with the old one's last.
  const bool servo = filters_->servo;
  Filters fresh(filters_->config);
  fresh.servo = servo;
  *filters_ = std::move(fresh);
  state_ = ContactState();
  taps_ = 0;
  tap_sign_ = 0.0;
  tap_force_W_.setZero();
  tap_force_count_ = 0;
  tap_tilt_ = TiltSums();
  wall_weight_ = 0.0;
  wall_normal_sum_.setZero();
  wall_point_sum_.setZero();
  wall_point_.setZero();
  gates_ = GateCounts();
  reject_run_ = 0;
  suspect_run_ = 0;
  last_gamma_ = 0.0;
  last_gamma_ns_ = 0;
  last_theta_ = 0.0;
  last_theta_ns_ = 0;
}

void ContactEstimator::Initialise(double theta, double gamma, int64_t t_ns) {
  Filters& f = *filters_;
  const double sigma_m = localiser_.moment_std();
  const bool first = !f.started;
  f.started = true;
  f.th = Eigen::Vector3d(theta, 0.0, 0.0);
  f.Pth = Eigen::Vector3d(localiser_.theta_var(), 1.0, 100.0).asDiagonal();
  if (f.servo) {
    // At rest on θ: θ* = θ / ratio, x1 = θ / b0, its rate unknown within
    // 1 rad/s (as the constant-acceleration filter's θ̇).
    f.z = Eigen::Vector4d(theta / f.servo_ratio, 0.0, theta / f.servo_b0, 0.0);
    f.Pz = Eigen::Vector4d(localiser_.theta_var() / (f.servo_ratio * f.servo_ratio), 1.0,
                           localiser_.theta_var() / (f.servo_b0 * f.servo_b0),
                           1.0 / (f.servo_b0 * f.servo_b0))
               .asDiagonal();
  }
  if (!f.bias.allFinite()) f.bias.setZero();
  if (!f.bias_y.allFinite()) f.bias_y.setZero();
  if (first && f.zero_open && f.zero.count() == 0)
    f.rod.Reset();  // The decoder's zero frames begin with the rod at rest.
  else
    f.rod.SetState(localiser_.DeflectionFromMoment(gamma - f.bias[0]), 0.0);
  if (f.zero_open && f.zero.count() == 0)
    f.zero_rod.SetState(f.rod.psi(), f.rod.psi_dot());
  const double slope = MomentSlope(f.rod.statics(), f.rod.psi());
  const double psi_var = (sigma_m / slope) * (sigma_m / slope);
  const Eigen::Matrix2d P_bias = f.P.bottomRightCorner<2, 2>();
  f.P.setZero();
  f.P(0, 0) = psi_var;
  f.P(1, 1) = 1e-2;
  if (options_.track_ft_bias) {
    if (first || !P_bias.allFinite()) {
      // The decoder zeroes on the first frames: b starts at 0 within the
      // moment noise, its rate unknown within the prior.
      f.P(2, 2) = sigma_m * sigma_m;
      f.P(3, 3) = options_.ft_bias_rate_prior_N_m_s * options_.ft_bias_rate_prior_N_m_s;
    } else {
      f.P.bottomRightCorner<2, 2>() = P_bias;
    }
    if (first || !f.P_y.allFinite()) {
      f.P_y.setZero();
      f.P_y(0, 0) = f.moment_y_std * f.moment_y_std;
      f.P_y(1, 1) = options_.ft_bias_rate_prior_N_m_s * options_.ft_bias_rate_prior_N_m_s;
    }
  }
  f.t_prev_ns = t_ns;
  last_gamma_ = gamma;
  last_gamma_ns_ = t_ns;
  last_theta_ = theta;
  last_theta_ns_ = t_ns;
  reject_run_ = 0;
  suspect_run_ = 0;
}

const ContactState& ContactEstimator::Update(const sensors::HapticSample& sample,
                                             const PoseEstimate& pose) {
  return Step(sample, &pose);
}

const ContactState& ContactEstimator::UpdateWithoutPose(
    const sensors::HapticSample& sample) {
  return Step(sample, nullptr);
}

const ContactState& ContactEstimator::Step(const sensors::HapticSample& sample,
                                           const PoseEstimate* pose) {
  Filters& f = *filters_;
  ContactState& s = state_;
  const int64_t t_ns = SampleTime(sample.stamp_ns);
  const double gamma_raw = sample.gamma();
  const double sigma_m = localiser_.moment_std();
  const double theta_var = localiser_.theta_var();
  const bool was_in_contact = s.in_contact;
  ++gates_.samples;
  s.onset = false;
  s.release = false;
  s.rejected = false;
  s.wall_push = 0.0;
  s.wall_push_std = 0.0;
  s.wall_push_normal = 0.0;
  s.wall_push_normal_std = 0.0;
  s.wall_push_per_theta_dot = 0.0;
  s.gamma_quasi_static = 0.0;
  s.stamp_ns = sample.stamp_ns;
  s.sample_time_ns = t_ns;

  // A frame that cannot be a measurement: refused, the previous decision
  // stands and the filters do not see it.
  auto refuse = [&](int64_t* counter) -> const ContactState& {
    ++*counter;
    s.rejected = true;
    s.rod = RodSample();
    s.rod.stamp_ns = sample.stamp_ns;
    s.rod.in_contact = s.in_contact;
    s.rod.pose_valid = false;
    ++reject_run_;
    return s;
  };
  if (!sample.wrench_A.allFinite() || !std::isfinite(sample.theta1))
    return refuse(&gates_.non_finite);

  // The decoder's zero windows (HapticSample::zero_window). A window opens
  // at its first frame, with the free rod's copy that runs open loop over it
  // (at rest at the log's start, else from the filter's rod); it closes after
  // bias_samples frames, or at the first frame not in it (a window cut short
  // by frames refused here). A window after the first is a rezero: the new
  // zero replaces the old one and its drift, and the moment's step at its
  // first frame is the zero's, not the rod's.
  bool rezero = false;
  if (f.zero_open && sample.zero_window != f.zero_index) f.zero_open = false;
  if (options_.model_ft_zero && sample.zero_window != 0 &&
      sample.zero_window != f.zero_index) {
    rezero = f.started;
    f.zero.Restart();
    f.zero_index = sample.zero_window;
    f.zero_open = true;
    f.zero_force.setZero();
    if (f.started) f.zero_rod.SetState(f.rod.psi(), f.rod.psi_dot());
  }

  if (!pose) {
    // No pose: the rod is driven by the last pose's rates, not turning (a
    // yaw acceleration is the difference of two poses' rates).
    f.yaw_accel = 0.0;
    f.has_pose_before = false;
  } else {
    // The yaw acceleration from the change of the yaw rate since the last
    // pose: a rate step (a controller turning the ROV) kicks the rod through
    // its inertia a few frames before the drag builds up. Bounded by what
    // the ROV can do.
    f.yaw_accel = 0.0;
    f.has_pose_before = false;
    const double dt_pose = common::StampDiffSeconds(t_ns, f.pose_ns);
    if (f.has_pose && dt_pose > 0.0 && dt_pose <= options_.max_frame_gap_s) {
      f.yaw_accel = std::clamp((pose->w_WB.z() - f.pose.w_WB.z()) / dt_pose,
                               -f.max_angular_accel, f.max_angular_accel);
      f.pose_before = f.pose;
      f.has_pose_before = true;
    }
    f.pose = *pose;
    f.pose_ns = t_ns;
    f.has_pose = true;
  }

  // The interval since the previous sample (s): the wall estimate forgets by
  // it, so that wall_memory_s is in seconds at any frame rate.
  double sample_interval_s = nominal_interval_s_;
  double theta = sample.theta1;
  bool restart = !f.started;
  model::RodBaseMotion base_now;  // at this sample, once θ is filtered
  if (f.started) {
    const double dt_raw = common::StampDiffSeconds(t_ns, f.t_prev_ns);
    if (!(dt_raw > 0.0) || dt_raw > options_.max_frame_gap_s) {
      ++gates_.clock_jumps;
      restart = true;
    } else if (reject_run_ >= options_.reinit_after_rejections) {
      restart = true;  // A run of refusals: the signal has stepped.
    } else {
      // The moment: the rod's largest change over the interval since the
      // last accepted moment.
      const double since_gamma_s = common::StampDiffSeconds(t_ns, last_gamma_ns_);
      const double max_step =
          f.c * (f.omega * options_.max_deflection_rad + f.theta_dot_max) *
              since_gamma_s +
          6.0 * sigma_m;
      if (!rezero && std::abs(gamma_raw - last_gamma_) > max_step)
        return refuse(&gates_.moment_rejected);
    }
  }
  if (restart) {
    if (f.started) ++gates_.reinitialisations;
    if (was_in_contact) {
      s.in_contact = false;
      s.release = true;
    }
    Initialise(sample.theta1, gamma_raw, t_ns);
  } else {
    const double dt = common::StampDiffSeconds(t_ns, f.t_prev_ns);
    f.t_prev_ns = t_ns;
    sample_interval_s = dt;
    // Free rod over [t_prev, t] under the base motion at t_prev; the base's
    // rate and acceleration within the servo's limits.
    const double th_dot = std::clamp(f.th[1], -f.theta_dot_max, f.theta_dot_max);
    const double th_ddot = std::clamp(f.th[2], -f.theta_ddot_max, f.theta_ddot_max);
    // The base's rate at the interval's start, turning at ṙ over it (the
    // rate at its end held over the interval would lead the rod by a frame
    // at a rate step).
    const model::RodBaseMotion base =
        f.has_pose_before ? BaseMotionOf(f.pose_before, f.yaw_accel, localiser_.p_BA(),
                                         f.th[0], th_dot, th_ddot)
                          : BaseMotion(th_dot, th_ddot);
    Eigen::Matrix4d F = Eigen::Matrix4d::Identity();
    F(0, 1) = dt;
    F(1, 0) = -f.omega * f.omega * dt;
    F(1, 1) = 1.0 - f.damping * dt;
    F(2, 3) = dt;
    Eigen::Matrix4d Q = Eigen::Matrix4d::Zero();
    const double q = kRodModelAccelDensity;
    Q.topLeftCorner<2, 2>() << q * dt * dt * dt / 3.0, q * dt * dt / 2.0,
        q * dt * dt / 2.0, q * dt;
    if (options_.track_ft_bias) {
      const double qb = options_.ft_bias_rate_walk * options_.ft_bias_rate_walk;
      Q.bottomRightCorner<2, 2>() << qb * dt * dt * dt / 3.0, qb * dt * dt / 2.0,
          qb * dt * dt / 2.0, qb * dt;
      // My's zero: the same random walk of its rate.
      Eigen::Matrix2d Fb;
      Fb << 1.0, dt, 0.0, 1.0;
      f.P_y = Fb * f.P_y * Fb.transpose() + Q.bottomRightCorner<2, 2>();
    }
    // The zero follows its rate only while free frames observe it: a long
    // hold (wall following) must not integrate an unobserved rate.
    if (!was_in_contact) {
      f.bias[0] += dt * f.bias[1];
      f.bias_y[0] += dt * f.bias_y[1];
    }
    // In contact the free rod is not observed and its uncertainty grows;
    // capped, so that a long hold does not widen the release threshold
    // beyond a deflection of kMaxFreePsiStd (the rod's rows and columns
    // scaled alike, so that P stays a covariance).
    f.P = F * f.P * F.transpose() + Q;
    const double cap = kMaxFreePsiStd * kMaxFreePsiStd;
    if (f.P(0, 0) > cap) {
      const double k = std::sqrt(cap / f.P(0, 0));
      f.P.topRows<2>() *= k;
      f.P.leftCols<2>() *= k;
    }

    // θ: constant-acceleration predict, gate and update (the rate and
    // acceleration the push and the held rod use).
    Eigen::Matrix3d A;
    A << 1, dt, 0.5 * dt * dt, 0, 1, dt, 0, 0, 1;
    const double j = kThetaJerkDensity;
    Eigen::Matrix3d Qt;
    Qt << std::pow(dt, 5) / 20, std::pow(dt, 4) / 8, std::pow(dt, 3) / 6,  //
        std::pow(dt, 4) / 8, std::pow(dt, 3) / 3, dt * dt / 2,             //
        std::pow(dt, 3) / 6, dt * dt / 2, dt;
    f.th = A * f.th;
    f.Pth = A * f.Pth * A.transpose() + j * Qt;
    // The servo's loop alongside: its state at the interval's start and its
    // prediction, for the free rod's drive over the interval.
    Eigen::Vector4d z_start, z_prior;
    Eigen::Matrix4d P_start, P_prior, A_interval;
    if (f.servo) {
      // z ← e^{A dt} z, the process noise by Van Loan's exponential of
      // [[−A, G q Gᵀ], [0, Aᵀ]] dt (G = e_θ̇*).
      Eigen::Matrix<double, 8, 8> vl = Eigen::Matrix<double, 8, 8>::Zero();
      vl.topLeftCorner<4, 4>() = -f.servo_A * dt;
      vl(1, 5) = kReferenceAccelDensity * dt;
      vl.bottomRightCorner<4, 4>() = f.servo_A.transpose() * dt;
      const Eigen::Matrix<double, 8, 8> e = vl.exp();
      A_interval = e.bottomRightCorner<4, 4>().transpose();
      Eigen::Matrix4d Qd = A_interval * e.topRightCorner<4, 4>();
      Qd = 0.5 * (Qd + Qd.transpose());
      z_start = f.z;
      P_start = f.Pz;
      f.z = A_interval * f.z;
      f.Pz = A_interval * f.Pz * A_interval.transpose() + Qd;
      z_prior = f.z;
      P_prior = f.Pz;
    }
    const double innov = sensors::WrapAngle(sample.theta1 - f.th[0]);
    const double S = f.Pth(0, 0) + theta_var;
    // The servo cannot turn faster than its velocity limit (plus the encoder's
    // resolution and backlash, 6 σ of them).
    const double since_theta_s = common::StampDiffSeconds(t_ns, last_theta_ns_);
    const double max_turn = f.theta_dot_max * since_theta_s + 6.0 * std::sqrt(theta_var);
    if (std::abs(innov) > options_.theta_gate_sigma * std::sqrt(S) ||
        std::abs(sensors::WrapAngle(sample.theta1 - last_theta_)) > max_turn) {
      ++gates_.theta_rejected;
      ++reject_run_;
      theta = f.th[0] = sensors::WrapAngle(f.th[0]);
    } else {
      const Eigen::Vector3d K = f.Pth.col(0) / S;
      f.th += K * innov;
      f.th[0] = sensors::WrapAngle(f.th[0]);
      f.Pth -= K * f.Pth.row(0);
      if (f.servo) {
        const Eigen::RowVector4d C = f.servo_M.row(0);
        const double innov_z = sensors::WrapAngle(sample.theta1 - C * f.z);
        const Eigen::Vector4d K_z =
            f.Pz * C.transpose() / (C * f.Pz * C.transpose() + theta_var);
        f.z += K_z * innov_z;
        f.Pz -= K_z * (C * f.Pz);
        f.Pz = 0.5 * (f.Pz + f.Pz.transpose());
      }
      last_theta_ = sample.theta1;
      last_theta_ns_ = t_ns;
      reject_run_ = 0;
    }
    if (f.servo) {
      // θ in (−π, π]: the loop's states shifted by the turn (θ* by
      // 2π / ratio, x1 by 2π / b0 leave ẋ2 and the rates unchanged).
      const double th_z = f.servo_M.row(0) * f.z;
      const double turn = sensors::WrapAngle(th_z) - th_z;
      if (turn != 0.0) {
        f.z[0] += turn / f.servo_ratio;
        f.z[2] += turn / f.servo_b0;
        z_start[0] += turn / f.servo_ratio;
        z_start[2] += turn / f.servo_b0;
        z_prior[0] += turn / f.servo_ratio;
        z_prior[2] += turn / f.servo_b0;
      }
    }
    if (f.servo) {
      // The servo's loop gives θ̇ and θ̈ through the interval (a reversal's
      // θ̈ rises and falls within 2–3 frames: held from the interval's start
      // it is wrong by most of its peak): the rod is stepped on the loop's
      // mean trajectory from the interval's start smoothed by this frame's
      // angle (z(t_prev | t), one Rauch–Tung–Striebel step: the reversal's
      // first frame is seen in θ(t) before the rod's moment at t is
      // predicted), the vehicle's part of the base motion at its constant
      // accelerations.
      const int steps = std::max(1, static_cast<int>(std::ceil(dt / kServoSubstep)));
      const double h = dt / steps;
      const Eigen::Matrix4d Ah = (f.servo_A * h).exp();
      const double yaw_rate = base.angular_velocity - th_dot;
      const double yaw_accel = base.angular_acceleration - th_ddot;
      const Eigen::Matrix4d G = P_start * A_interval.transpose() *
                                P_prior.ldlt().solve(Eigen::Matrix4d::Identity());
      Eigen::Vector4d z = z_start + G * (f.z - z_prior);
      const double theta0 = f.servo_M.row(0) * z;
      for (int i = 0; i < steps; ++i) {
        const double tau = i * h;
        const Eigen::Vector3d th_i = f.servo_M * z;
        model::RodBaseMotion b = base;
        b.angle += th_i[0] - theta0 + yaw_rate * tau + 0.5 * yaw_accel * tau * tau;
        b.angular_velocity = yaw_rate + yaw_accel * tau +
                             std::clamp(th_i[1], -f.theta_dot_max, f.theta_dot_max);
        b.angular_acceleration =
            yaw_accel + std::clamp(th_i[2], -f.theta_ddot_max, f.theta_ddot_max);
        b.v_WA += base.a_WA * tau;
        f.rod.Step(h, b);
        if (f.zero_open) f.zero_rod.Step(h, b);
        z = Ah * z;
      }
    } else {
      const int steps = std::max(1, static_cast<int>(std::ceil(dt / kRodSubstep)));
      for (int i = 0; i < steps; ++i) {
        f.rod.Step(dt / steps, base);
        if (f.zero_open) f.zero_rod.Step(dt / steps, base);
      }
    }
    base_now = BaseMotion(std::clamp(f.th[1], -f.theta_dot_max, f.theta_dot_max),
                          std::clamp(f.th[2], -f.theta_ddot_max, f.theta_ddot_max));
    last_gamma_ = gamma_raw;
    last_gamma_ns_ = t_ns;
    if (!std::isfinite(f.rod.psi()) || !std::isfinite(f.rod.psi_dot()) ||
        std::abs(f.rod.psi()) > options_.max_deflection_rad || !f.P.allFinite() ||
        !f.th.allFinite() || !f.Pth.allFinite() || !f.z.allFinite() ||
        !f.Pz.allFinite()) {
      // Diverged (an input the gates let through): restart at the sample.
      ++gates_.filter_divergences;
      ++gates_.reinitialisations;
      if (was_in_contact) {
        s.in_contact = false;
        s.release = true;
      }
      Initialise(sample.theta1, gamma_raw, t_ns);
      theta = sample.theta1;
    }
  }
  if (restart) base_now = BaseMotion(0.0, 0.0);
  // In a zero window the zero's error is the free rod's share of the zero:
  // b = −Γ̄, the open-loop model's mean moment over the window's frames so
  // far (model::FreeRodZero), with the variance of that mean from the
  // model's error; the window's measurements do not update it (their sum is
  // zero by construction: what they say of b is that constraint), only the
  // rod's state. At the window's end b starts from there.
  if (f.zero_open) {
    const double g0 = f.zero_rod.BaseMoment();
    f.zero.Add(
        g0, f.zero_rod.psi(), localiser_.length(),
        std::hypot(options_.free_model_rel_std * g0, options_.free_model_abs_std_N_m));
    f.zero_force = f.zero.force();
    f.bias[0] = -f.zero.moment();
    if (options_.track_ft_bias) {
      f.P.block<2, 2>(0, 2).setZero();
      f.P.block<2, 2>(2, 0).setZero();
      f.P(2, 3) = f.P(3, 2) = 0.0;
      f.P(2, 2) = f.zero.moment_var(sigma_m);
    }
  }
  const Eigen::Vector2d zero_bias = f.bias;
  const Eigen::Matrix2d zero_bias_cov = f.P.bottomRightCorner<2, 2>();
  const double gamma = gamma_raw - f.bias[0];
  s.gamma = gamma;
  s.ft_bias = f.bias[0];
  s.ft_bias_y = f.bias_y[0];
  s.ft_bias_rate = f.bias[1];
  s.ft_bias_cov = f.P.bottomRightCorner<2, 2>();
  s.ft_zero_moment = f.zero.moment();
  s.ft_zero_force = f.zero_force;

  // Innovation of the free-rod hypothesis: z = Γ(ψ) + b, the rod law's
  // moment (the elastica's with large deflection, as the filter's dynamics
  // and DeflectionFromMoment), linearised at the predicted ψ.
  const double gamma_free = f.rod.statics().MomentFromDeflection(f.rod.psi());
  const double model_std = std::hypot(options_.free_model_rel_std * gamma_free,
                                      options_.free_model_abs_std_N_m);
  Eigen::Vector4d H(MomentSlope(f.rod.statics(), f.rod.psi()), 0.0, 1.0, 0.0);
  const double S = H.dot(f.P * H) + sigma_m * sigma_m + model_std * model_std;
  const double sigma = std::sqrt(S);
  const double r = gamma - gamma_free;
  s.gamma_free = gamma_free;
  s.residual_sigma = sigma;
  // Out of the plane: the free rod gives My = 0.
  const double S_y = f.P_y(0, 0) + f.moment_y_std * f.moment_y_std;
  const double r_y = sample.wrench_A[4] - f.bias_y[0];
  s.moment_y = r_y;
  s.moment_y_sigma = std::sqrt(S_y);
  s.onset_chi2 = r * r / S + (S_y > 0.0 ? r_y * r_y / S_y : 0.0);
  s.theta = theta;
  s.theta_dot = f.th[1];
  s.psi = localiser_.DeflectionFromMoment(gamma);

  // The wall only pushes. With the tip on the wall the chord does not turn
  // (ψ̇ = −θ̇_abs, ψ̈ = −θ̈_abs), and the wall's force is what holds the rod at
  // the measured deflection against its stiffness, drag, inertia and damping
  // (model::RodDynamics::ContactForce): quasi-statically F·L = Γ. A contact
  // lasts while that push exceeds off_sigma of its noise.
  const double F_L = f.rod.ContactForce(base_now, s.psi, -base_now.angular_velocity,
                                        -base_now.angular_acceleration) *
                     localiser_.length();
  s.gamma_quasi_static =
      -f.rod.ContactForce(base_now, 0.0, 0.0, 0.0) * localiser_.length();
  const double push_side = tap_sign_ != 0.0 ? tap_sign_ : 1.0;
  double dFL_dtheta_dot = 0.0;
  {
    // The push's sensitivity to the base's rate, by a forward difference.
    constexpr double kRateStep = 1e-3;  // rad/s
    const model::RodBaseMotion b2 =
        restart ? BaseMotion(kRateStep, 0.0)
                : BaseMotion(
                      std::clamp(f.th[1], -f.theta_dot_max, f.theta_dot_max) + kRateStep,
                      std::clamp(f.th[2], -f.theta_ddot_max, f.theta_ddot_max));
    const double F_L2 =
        f.rod.ContactForce(b2, s.psi, -b2.angular_velocity, -b2.angular_acceleration) *
        localiser_.length();
    dFL_dtheta_dot = (F_L2 - F_L) / kRateStep;
  }
  s.wall_push_per_theta_dot = push_side * dFL_dtheta_dot;
  s.wall_push = push_side * F_L;
  s.wall_push_std =
      std::hypot(sigma_m, std::hypot(options_.free_model_rel_std * (F_L - gamma),
                                     options_.free_model_abs_std_N_m));
  // The wall pushes along its normal: out of the plane, −My = q Mz (the
  // tap's q from its moments so far, shrunk towards the vertical by its
  // prior), so the push is (Mz-push, −My) along (1, q)/√(1 + q²), with that
  // direction's noise. A vertical wall (q = 0) gives the in-plane push alone.
  {
    const OutOfPlane t =
        localiser_.TiltFromMoments(tap_tilt_.gg, tap_tilt_.gm, tap_tilt_.n);
    const double q = t.valid ? t.q : 0.0;
    const double u = 1.0 / std::sqrt(1.0 + q * q);
    s.wall_push_normal = u * (s.wall_push - q * push_side * r_y);
    s.wall_push_normal_std = u * std::hypot(s.wall_push_std, q * s.moment_y_sigma);
  }
  if (!was_in_contact || s.release) {
    if (!s.release && s.onset_chi2 > f.chi2_on) {
      s.in_contact = true;
      s.onset = true;
      s.tap = taps_++;
      tap_sign_ = r > 0 ? 1.0 : -1.0;
      s.wall_push = tap_sign_ * F_L;
      s.wall_push_per_theta_dot = tap_sign_ * dFL_dtheta_dot;
      s.wall_push_normal = s.wall_push;
      s.wall_push_normal_std = s.wall_push_std;
      tap_force_W_.setZero();
      tap_force_count_ = 0;
      tap_tilt_ = TiltSums();
    }
  } else if (s.wall_push_normal < options_.off_sigma * s.wall_push_normal_std) {
    s.in_contact = false;
    s.release = true;
  }

  // A free sample whose innovation is beyond off_sigma may be the start of a
  // contact: it does not update the free rod, so that the filter does not
  // follow the onset. A run of such samples that never reaches on_sigma is
  // the model drifting, and updates again.
  // Suspect on either test: Mz alone beyond off_sigma, or (Mz, My) beyond its
  // 2-dof quantile (a push in the plane must not leak into the zero while the
  // 2-dof statistic, which spreads its threshold over My too, stays below).
  const bool suspect = !s.in_contact && (std::abs(r) > options_.off_sigma * sigma ||
                                         s.onset_chi2 > f.chi2_off);
  suspect_run_ = suspect ? suspect_run_ + 1 : 0;
  if (s.in_contact) {
    // Held at the measured contact state, so that after the release the free
    // rod starts from where the wall left it (a quasi-static release at rest,
    // a dynamic one ringing down).
    f.rod.SetState(s.psi, -base_now.angular_velocity);
    const double slope = MomentSlope(f.rod.statics(), s.psi);
    const double psi_var = (sigma_m / slope) * (sigma_m / slope);
    f.P.topRows<2>().setZero();
    f.P.leftCols<2>().setZero();
    f.P(0, 0) = psi_var;
    f.P(1, 1) = 2.0 * psi_var / (sample_interval_s * sample_interval_s) + f.Pth(1, 1);
  } else if (!suspect || suspect_run_ > kMaxSuspectRun) {
    // Measurement update of the free rod and the zero: z = Γ(ψ) + b.
    const Eigen::Vector4d K = f.P * H / S;
    const double psi = f.rod.psi() + K[0] * r;
    const double psi_dot = f.rod.psi_dot() + K[1] * r;
    f.rod.SetState(psi, psi_dot);
    if (options_.track_ft_bias) f.bias += K.tail<2>() * r;
    f.P -= K * (H.transpose() * f.P);
    f.P = 0.5 * (f.P + f.P.transpose());
    if (f.zero_open) {
      // b held at the window's (uncorrelated with the rod's state there, so
      // the rod's update above is the one with b known to its variance).
      f.bias = zero_bias;
      f.P.block<2, 2>(0, 2).setZero();
      f.P.block<2, 2>(2, 0).setZero();
      f.P.bottomRightCorner<2, 2>() = zero_bias_cov;
    }
    if (options_.track_ft_bias) {
      // My's zero: z_y = b_y.
      const Eigen::Vector2d K_y = f.P_y.col(0) / S_y;
      f.bias_y += K_y * r_y;
      f.P_y -= K_y * f.P_y.row(0);
      f.P_y = 0.5 * (f.P_y + f.P_y.transpose());
    }
  }

  if (f.zero_open && f.zero.count() >= f.bias_samples) f.zero_open = false;

  if (f.has_pose && pose) {
    s.rod = localiser_.Rod(theta, s.psi, *pose);
    s.rod.stamp_ns = sample.stamp_ns;
    s.rod.in_contact = s.in_contact;
    s.rod.pose_valid = true;
  } else {
    s.rod = RodSample();
    s.rod.stamp_ns = sample.stamp_ns;
    s.rod.in_contact = s.in_contact;
    s.rod.pose_valid = false;
  }

  if (s.in_contact && pose) {
    // The contact force in W, summed over the tap: its direction is the
    // wall normal; its angular variance ≈ N σ_F² / |ΣF|².
    const Eigen::Matrix3d R_WA = pose->q_WB.toRotationMatrix() * RotZ(theta);
    // The measured force plus the free rod's share of the decoder's zero.
    const Eigen::Vector3d F_A(sample.wrench_A[0] + f.zero_force[0],
                              sample.wrench_A[1] + f.zero_force[1], 0.0);
    tap_force_W_ += R_WA * F_A;
    ++tap_force_count_;
    Eigen::Vector2d n_A;
    const double normal_var =
        localiser_.NormalFromForce(tap_force_W_, tap_force_count_, R_WA, &n_A);
    // The wall's tilt out of the sweep plane from −My against Γ, forgotten
    // over a few frames (the tilt changes along a rough wall). The raw My:
    // with the tracked zero removed the tilt came out worse (mesh_wall NEES
    // in bounds 0.917 / 0.955 / 0.951 against 0.921 / 0.967 / 0.951).
    tap_tilt_.gg = kTiltForget * tap_tilt_.gg + s.gamma * s.gamma;
    tap_tilt_.gm = kTiltForget * tap_tilt_.gm - s.gamma * sample.wrench_A[4];
    ++tap_tilt_.n;
    OutOfPlane tilt = localiser_.TiltFromMoments(tap_tilt_.gg, tap_tilt_.gm, tap_tilt_.n);
    // Vertical unless the Bayes factor says tilted (as LogLocaliser does).
    if (tilt.valid && tilt.q * tilt.q <= std::log1p(1.0 / tilt.q_var) * tilt.q_var)
      tilt.q = 0.0;
    s.point = localiser_.Localise(theta, s.psi, n_A, normal_var, *pose,
                                  localiser_.length(), 0.0, tilt);
    s.point.stamp_ns = sample.stamp_ns;
    s.point.tap = s.tap;
    if (pose->bridged_gap) s.point.flags |= kPoseInterpolated;
    UpdateWall(s.point, *pose, sample_interval_s);
  }
  if (pose && state_.wall.valid) {
    // Keep the distance current as the ROV moves.
    s.wall.distance_m = s.wall.normal_W.dot(pose->p_WB - wall_point_);
  }
  return s;
}

model::RodBaseMotion ContactEstimator::BaseMotion(double theta_dot,
                                                  double theta_ddot) const {
  const Filters& f = *filters_;
  if (!f.has_pose)
    return model::MakeRodBaseMotion(0.0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                    localiser_.p_BA(), f.th[0], theta_dot, theta_ddot);
  return BaseMotionOf(f.pose, f.yaw_accel, localiser_.p_BA(), f.th[0], theta_dot,
                      theta_ddot);
}

void ContactEstimator::UpdateWall(const ContactPoint& p, const PoseEstimate& pose,
                                  double sample_interval_s) {
  // Exponential forgetting with time constant wall_memory_s over the time in
  // contact: each contact sample forgets by the interval since the previous
  // sample (a weighted mean of equally spaced samples does not depend on how
  // many there are per second, only on their weights' decay in time).
  const double keep = std::exp(-sample_interval_s / options_.wall_memory_s);
  Eigen::Vector3d n = p.normal_W;
  n.z() = 0.0;
  if (n.norm() < 1e-6) return;
  n.normalize();
  wall_weight_ = keep * wall_weight_ + 1.0;
  wall_normal_sum_ = keep * wall_normal_sum_ + n;
  wall_point_sum_ = keep * wall_point_sum_ + p.p_WC;
  WallEstimate& w = state_.wall;
  w.contacts = std::min(w.contacts + 1, 1 << 30);
  const Eigen::Vector3d nn = wall_normal_sum_.normalized();
  wall_point_ = wall_point_sum_ / wall_weight_;
  w.valid = true;
  w.normal_W = nn;
  w.distance_m = nn.dot(pose.p_WB - wall_point_);
  w.heading_rad = std::atan2(nn.x(), -nn.y());  // tangent ẑ × n
}

}  // namespace feeler::contact
