// Planar Fossen model of the BlueROV2 (SYSTEM.md §8) with a separate depth
// loop and the antenna's reaction as an input.
//
//   (M_RB + M_A) ν̇ + D(ν) ν = τ + τ_antenna,   ν = (u, v, r) in B,
//   η̇ = R(φ) ν,   η = (x, y, φ) in W,
//   M_RB + M_A = diag(m − X_u̇, m − Y_v̇, I_zz − N_ṙ),
//   D(ν) = −diag(X_u, Y_v, N_r) + ½ ρ C_D diag(A_x |u|, A_y |v|, A_n |r|).
// Yaw quadratic term: the moment ½ ρ C_D A_n |r| r (N·m) with A_n read as an
// effective area moment (m⁵ "as used"), i.e. N_{r|r|} = −½ ρ C_D A_n
// (17.5 N·m·s² for the defaults, the order of the literature's BlueROV2 value
// of 18.2). Coriolis and restoring terms are omitted in the plane (SYSTEM.md §8).
//
// τ = (X, Y, N) in B from the thrusters: the planar rows (X, Y, N) of the
// allocation B·T (RovConfig::thruster_allocation, rows X Y Z K M N). Note: in
// SYSTEM.md's matrix the N row is −0.2507 × the X row (all four horizontal
// thrusters with the same yaw arm sign), so yaw is not independently
// actuated and a pure surge wrench is allocated only in the least-squares
// sense; the real BlueROV2 alternates the signs of N. Callers that need a
// pure wrench can pass τ directly. The
// antenna reaction: a force f_B (N, in B, at A = p_BA) and a moment m_z (N·m
// about z) at A, giving τ_antenna = (f_x, f_y, m_z + (p_BA × f_B)_z), i.e. the
// yaw moment about the centre of mass through the lever h.
//
// Depth: z (W, up; depth = −z) follows its reference through the regulated
// heave loop, critically damped second order with ω_d = 2/τ_d:
//   z̈ = ω_d² (z_ref − z) − 2 ω_d ż
// (a step reaches 63 % in ≈ 1.07 τ_d, as the first-order loop of time
// constant τ_d would; unlike it, the heave velocity is continuous, so an IMU
// sees the vertical acceleration). Exact update for z_ref held over the step. Roll and
// pitch are not simulated: they are inputs (small attitude disturbances) that
// only enter the output pose X_WB = (x, y, z) · Rz(φ) Ry(pitch) Rx(roll).
//
// Integrator: classical RK4 on (η, ν) with τ held over the step; 1 kHz is
// far inside its stability region (the fastest pole, yaw damping
// |N_r|/(I_zz − N_ṙ) ≈ 0.25 s⁻¹ plus drag, is slow). No allocation in Step().
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "feeler/config/system_config.h"

namespace feeler::model {

struct RovState {
  Eigen::Vector3d eta = Eigen::Vector3d::Zero();  ///< (x, y, φ) in W (m, m, rad).
  Eigen::Vector3d nu = Eigen::Vector3d::Zero();   ///< (u, v, r) in B (m/s, rad/s).
  double z = 0.0;      ///< Height of B in W (m, up; depth = −z).
  double z_dot = 0.0;  ///< Heave velocity ż (m/s, up).
  double roll = 0.0;   ///< Attitude disturbance (rad), held.
  double pitch = 0.0;  ///< Attitude disturbance (rad), held.
};

struct RovInput {
  Eigen::Vector3d tau = Eigen::Vector3d::Zero();          ///< (X, Y, N) in B (N, N·m).
  Eigen::Vector3d f_B_antenna = Eigen::Vector3d::Zero();  ///< Force at A, in B (N).
  double m_z_antenna = 0.0;                               ///< Moment at A about z (N·m).
  double z_reference = 0.0;  ///< Height reference of the depth loop (m, up).
};

class RovModel {
 public:
  using Vector6d = Eigen::Matrix<double, 6, 1>;

  /// rov: the planar parameters; joint: p_BA = (offset, 0, height).
  RovModel(const config::RovConfig& rov, const config::JointConfig& joint);

  void Reset(const RovState& state) {
    state_ = state;
    nu_dot_.setZero();
    z_ddot_ = 0.0;
  }
  const RovState& state() const { return state_; }
  /// ν̇ (in B) evaluated at the start of the last step.
  const Eigen::Vector3d& nu_dot() const { return nu_dot_; }
  /// Heave acceleration z̈ (m/s², up) at the end of the last step.
  double z_ddot() const { return z_ddot_; }
  /// The pose of B in W.
  Eigen::Isometry3d X_WB() const;
  Eigen::Vector3d p_BA() const { return p_BA_; }

  /// Advances by dt (s, > 0; dt <= 0 does nothing).
  void Step(double dt, const RovInput& input);

  /// ν̇ = (M_RB + M_A)⁻¹ (τ + τ_antenna − D(ν) ν).
  Eigen::Vector3d Acceleration(const Eigen::Vector3d& nu, const RovInput& input) const;
  /// D(ν) ν (N, N, N·m).
  Eigen::Vector3d Damping(const Eigen::Vector3d& nu) const;
  /// τ_antenna = (f_x, f_y, m_z + (p_BA × f)_z).
  Eigen::Vector3d AntennaWrench(const RovInput& input) const;

  /// The six-axis wrench (X Y Z K M N) of thrusts T1…T6 (N).
  Vector6d WrenchFromThrust(const Vector6d& thrust) const;
  /// Least-squares thrusts for a desired wrench (X Y Z K M N): the
  /// pseudo-inverse (minimum norm; the unactuated pitch row is ignored), then,
  /// if a thruster exceeds ±max_thrust_n, all thrusts scaled down by the same
  /// factor (saturation that keeps the wrench's direction).
  Vector6d AllocateThrust(const Vector6d& wrench) const;
  /// The planar rows (X, Y, N) of a wrench.
  static Eigen::Vector3d PlanarWrench(const Vector6d& wrench) {
    return Eigen::Vector3d(wrench(0), wrench(1), wrench(5));
  }

  /// Terminal surge speed under a constant surge force F (N), from
  /// −X_u u + ½ ρ C_D A_x |u| u = F (closed form).
  double TerminalSurgeSpeed(double force) const;

 private:
  config::RovConfig config_;
  Eigen::Vector3d p_BA_;
  Eigen::Vector3d mass_;       // diagonal of M_RB + M_A
  Eigen::Vector3d linear_;     // −(X_u, Y_v, N_r) > 0
  Eigen::Vector3d quadratic_;  // ½ ρ C_D (A_x, A_y, A_n)
  Eigen::Matrix<double, 6, 6> allocation_pinv_;
  RovState state_;
  Eigen::Vector3d nu_dot_ = Eigen::Vector3d::Zero();
  double z_ddot_ = 0.0;
};

}  // namespace feeler::model
