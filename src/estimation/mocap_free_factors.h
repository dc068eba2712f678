// Factors of the mocap-free window (WindowEstimator::Options::fixed_planes,
// velocity_gauss_markov_std_m_s).
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <cmath>
#include <memory>

#include "estimation/check.h"
#include "estimation/factors.h"

namespace feeler::estimation::internal {

// A contact on a wall held constant, n·x = d (n unit, out of the wall, in W):
// PlaneContactFactor with its plane blocks fixed, so that it is a keyframe
// measurement like the motion capture's (q_i, p_i, v_i, b_i only). A free
// plane and the poses turned together about z cost nothing but the window
// prior's linearisation; a wall fixed in W cannot turn. 1 residual; the
// Jacobians are PlaneContactFactor's.
class FixedPlaneContactFactor : public ceres::SizedCostFunction<1, 4, 3, 3, 6> {
 public:
  /// Takes ownership of `plane_contact` (a PlaneContactFactor, not null).
  FixedPlaneContactFactor(ceres::CostFunction* plane_contact, const Eigen::Vector3d& n_W,
                          double d_m)
      : plane_contact_(plane_contact), n_W_(n_W), d_m_(d_m) {
    FEELER_ESTIMATION_CHECK(plane_contact != nullptr && n_W.allFinite() &&
                                std::isfinite(d_m) && std::abs(n_W.norm() - 1.0) < 1e-6,
                            "fixed plane: a contact factor and a unit normal");
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const double* blocks[6] = {x[0], x[1], x[2], x[3], n_W_.data(), &d_m_};
    if (jacobians == nullptr) return plane_contact_->Evaluate(blocks, residual, nullptr);
    double* J[6] = {jacobians[0], jacobians[1], jacobians[2],
                    jacobians[3], nullptr,      nullptr};
    return plane_contact_->Evaluate(blocks, residual, J);
  }

 private:
  std::unique_ptr<ceres::CostFunction> plane_contact_;
  Eigen::Vector3d n_W_;
  double d_m_;
};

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
