// Factors of the mocap-free window (WindowEstimator::Options::fixed_planes,
// velocity_gauss_markov_std_m_s).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <memory>

#include "estimation/check.h"
#include "estimation/factors.h"

namespace feeler::estimation::internal {

// A contact on a wall held constant, n·x = d (n unit, out of the wall, in W):
// the point-to-plane distance of PlaneContactFactor with its plane fixed, so
// that it is a keyframe measurement like the motion capture's (q_i, p_i, v_i,
// b_i only). A free plane and the poses turned together about z cost nothing
// but the window prior's linearisation; a wall fixed in W cannot turn.
//
// The distance is divided by its σ at the current state (a gradient-weighted,
// Sampson residual), not by a σ frozen when the contact is attached:
//
//   r = e(x) / σ(x),   e = n·p_WT(x) − d − ρ,
//   σ² = (n·R_t g_θ)² var_θ + (n·R_t g_ψ)² var_ψ + var_rest,
//
// g_θ, g_ψ = ∂p_BT/∂θ, ∂p_BT/∂ψ (B, from the rod model at the measured
// angles), R_t the body's attitude at the contact's instant. θ and ψ enter
// the model as inputs; their noise is an error in the variables: the part of
// e that it makes, (n·R_t g_ψ) δψ, depends on the attitude. With σ frozen,
// Σ e² is lowest where the wall-normal component of the chord's turn
// n·R_t g_ψ is smallest, i.e. with the chord turned towards the wall normal
// (pool_wall_long: the chord at 0.55 rad from it), and a wall followed at a
// constant distance touches it at one chord angle, so that the contacts alone
// barely separate the yaw from the wall-normal position: the least squares
// turned the yaw by −7.3° in 180 s and −54° in 600 s (pool_wall_long seed 1,
// chord at 0.55 rad from the normal). With σ(x) the expected r² is 1 at every
// attitude and the score has zero mean at the truth (to first order: the
// profile likelihood of the true angles, linearised), whatever the angles'
// variances' common scale, provided var_rest is the white error that does not
// come from the angles: a var_rest off the actual one by Δ leaves the fraction
// |Δ| / σ² of the pull, towards the chord's turn for Δ > 0 and away from it
// for Δ < 0 (contacts with more unmodelled white error than var_rest). The derivative of
// σ is in the Jacobian (through R_t: the attitude and the gyro bias). var_rest (time
// offset, model) is taken as constant, > 0. 1 residual.
class FixedPlaneContactFactor : public ceres::SizedCostFunction<1, 4, 3, 3, 6> {
 public:
  FixedPlaneContactFactor(const ImuPreintegration& to_sample,
                          const model::MeasurementModel& model,
                          const Eigen::Vector3d& p_BA, double theta, double psi,
                          double radius_m, const Eigen::Vector3d& n_W, double d_m,
                          double theta_var, double psi_var, double rest_var)
      : plane_contact_(to_sample, model, p_BA, theta, psi, radius_m, 1.0),
        delta_(to_sample),
        n_W_(n_W),
        d_m_(d_m),
        theta_var_(theta_var),
        psi_var_(psi_var),
        rest_var_(rest_var) {
    FEELER_ESTIMATION_CHECK(
        n_W.allFinite() && std::isfinite(d_m) && std::abs(n_W.norm() - 1.0) < 1e-6,
        "fixed plane: a unit normal and a finite offset");
    FEELER_ESTIMATION_CHECK(theta_var >= 0 && psi_var >= 0 && rest_var > 0,
                            "fixed plane: variances ≥ 0, the rest > 0");
    using Jet2 = ceres::Jet<double, 2>;
    const Eigen::Matrix<Jet2, 3, 1> p_BT = model.TipPositionInW<Jet2>(
        Eigen::Matrix<Jet2, 3, 3>::Identity(), Eigen::Matrix<Jet2, 3, 1>::Zero(),
        p_BA.cast<Jet2>(), Jet2(theta, 0), Jet2(psi, 1));
    for (int a = 0; a < 3; ++a) {
      g_theta_B_[a] = p_BT[a].v[0];
      g_psi_B_[a] = p_BT[a].v[1];
    }
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const double* blocks[6] = {x[0], x[1], x[2], x[3], n_W_.data(), &d_m_};
    double e = 0.0;
    if (jacobians == nullptr) {
      if (!plane_contact_.Evaluate(blocks, &e, nullptr)) return false;
    } else {
      double* J[6] = {jacobians[0], jacobians[1], jacobians[2],
                      jacobians[3], nullptr,      nullptr};
      if (!plane_contact_.Evaluate(blocks, &e, J)) return false;
    }
    const PropagatedPose pose(delta_, x[0], x[1], x[2], x[3]);
    const Eigen::Vector3d a_t = pose.R_t * g_theta_B_, a_p = pose.R_t * g_psi_B_;
    const double s_t = n_W_.dot(a_t), s_p = n_W_.dot(a_p);
    const double sigma2 = s_t * s_t * theta_var_ + s_p * s_p * psi_var_ + rest_var_;
    const double sigma = std::sqrt(sigma2);
    residual[0] = e / sigma;
    if (!std::isfinite(residual[0])) return false;
    if (jacobians == nullptr) return true;
    const double inv_sigma = 1.0 / sigma;
    for (int b = 0; b < 4; ++b) {
      if (jacobians[b] == nullptr) continue;
      const int n = b == 0 ? 4 : b == 3 ? 6 : 3;
      for (int k = 0; k < n; ++k) jacobians[b][k] *= inv_sigma;
    }
    if (jacobians[0] != nullptr) {
      // ∂s/∂δ = 2 (R_t g × n)ᵀ for the rotation Exp(2δ) R in W (Ceres'
      // quaternion tangent); ∂r/∂δ gains −e/σ² ∂σ/∂δ, ∂σ/∂δ = Σ s var ∂s/∂δ / σ.
      const Eigen::RowVector3d ds_dd =
          (2.0 * (s_t * theta_var_ * a_t.cross(n_W_) + s_p * psi_var_ * a_p.cross(n_W_)))
              .transpose();
      const Eigen::RowVector3d J = (-e * inv_sigma * inv_sigma * inv_sigma) * ds_dd;
      Eigen::Map<Eigen::Matrix<double, 1, 4>> J_q(jacobians[0]);
      J_q += J * pose.P.transpose();
    }
    if (jacobians[3] != nullptr) {
      // R_t = R_i ΔR Exp(φ(b_g)): ∂s/∂b_g = −nᵀ R_t [g]× M.
      const Eigen::RowVector3d ds_dbg = -(s_t * theta_var_ * n_W_.transpose() * pose.R_t *
                                              common::so3::Skew<double>(g_theta_B_) +
                                          s_p * psi_var_ * n_W_.transpose() * pose.R_t *
                                              common::so3::Skew<double>(g_psi_B_)) *
                                        pose.M;
      Eigen::Map<Eigen::Matrix<double, 1, 6>> J_b(jacobians[3]);
      J_b.head<3>() += (-e * inv_sigma * inv_sigma * inv_sigma) * ds_dbg;
    }
    return true;
  }

 private:
  PlaneContactFactor plane_contact_;
  PreintegratedDelta delta_;
  Eigen::Vector3d n_W_;
  double d_m_;
  Eigen::Vector3d g_theta_B_, g_psi_B_;
  double theta_var_, psi_var_, rest_var_;
};

// The variance of a contact's distance from a fixed wall n·x = d,
// e = n·(p_WB + R_WB p_BC) − d, for the association gate: the pose's
// covariance `cov_pose` over (φ, δp) (R_WB = Exp(φ) R̂_WB, φ in W; p_WB =
// p̂_WB + δp), ∂e/∂φ = (R_WB p_BC × n)ᵀ, ∂e/∂p = nᵀ; plus the contact's
// localisation covariance `cov_B` (in B) along n and the wall's offset σ.
inline double FixedPlaneDistanceVariance(const Eigen::Vector3d& n_W,
                                         const Eigen::Matrix3d& R_WB,
                                         const Eigen::Vector3d& p_BC,
                                         const Eigen::Matrix<double, 6, 6>& cov_pose,
                                         const Eigen::Matrix3d& cov_B,
                                         double wall_std_m) {
  Eigen::Matrix<double, 6, 1> J;
  J.head<3>() = (R_WB * p_BC).cross(n_W);
  J.tail<3>() = n_W;
  const Eigen::Vector3d n_B = R_WB.transpose() * n_W;
  return std::max(0.0, J.dot(cov_pose * J)) + std::max(0.0, n_B.dot(cov_B * n_B)) +
         wall_std_m * wall_std_m;
}

// The body's velocity as a first-order Gauss–Markov process between
// consecutive keyframes (the mocap-free motion prior): a ROV in still water
// moves at a bounded speed, so its velocity in W relaxes to zero with time
// constant τ and has the stationary standard deviation σ:
//
//   v_j = a v_i + w,   a = exp(−Δt/τ),   w ~ N(0, σ² (1 − a²) I),
//   r   = (v_j − a v_i) / (σ √(1 − a²)).
//
// Without it nothing bounds the velocity along a wall (the accelerometer
// bias along it and the tilt about the wall normal are not observed).
// 3 residuals; parameters v_i, v_j; analytic Jacobians.
class VelocityGaussMarkovFactor : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  VelocityGaussMarkovFactor(double dt_s, double sigma_m_s, double tau_s) {
    FEELER_ESTIMATION_CHECK(dt_s > 0 && sigma_m_s > 0 && tau_s > 0,
                            "Gauss-Markov velocity: dt, sigma and tau must be > 0");
    a_ = std::exp(-dt_s / tau_s);
    inv_sigma_ = 1.0 / (sigma_m_s * std::sqrt(1.0 - a_ * a_));
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const double* vi = x[0];
    const double* vj = x[1];
    for (int k = 0; k < 3; ++k) residual[k] = inv_sigma_ * (vj[k] - a_ * vi[k]);
    if (jacobians == nullptr) return true;
    for (int b = 0; b < 2; ++b) {
      if (jacobians[b] == nullptr) continue;
      const double d = b == 0 ? -a_ * inv_sigma_ : inv_sigma_;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) jacobians[b][3 * r + c] = r == c ? d : 0.0;
    }
    return true;
  }

 private:
  double a_ = 0.0, inv_sigma_ = 0.0;
};

}  // namespace feeler::estimation::internal
