// Factors of the mocap-free mode (estimation/free_smoother.h).
#pragma once

#include <ceres/ceres.h>

#include <cmath>

#include "estimation/check.h"

namespace feeler::estimation::internal {

// Gauss–Markov prior on the body's velocity through the water between
// consecutive keyframes i, j (Δt apart): v_j = a v_i + w with a = exp(−Δt/τ)
// and w ~ N(0, σ² (1 − a²) I), the stationary process of standard deviation
// σ per axis (m/s) and correlation time τ (s):
//   r = (v_j − a v_i) / (σ √(1 − a²)).
// 3 residuals; parameters v_i, v_j (W).
class VelocityGaussMarkovFactor {
 public:
  VelocityGaussMarkovFactor(double dt_s, double sigma_m_s, double tau_s)
      : a_(std::exp(-dt_s / tau_s)) {
    FEELER_ESTIMATION_CHECK(dt_s > 0 && sigma_m_s > 0 && tau_s > 0,
                            "Gauss-Markov velocity prior needs dt, sigma, tau > 0");
    inv_sigma_ = 1.0 / (sigma_m_s * std::sqrt(1.0 - a_ * a_));
  }

  template <typename T>
  bool operator()(const T* v_i, const T* v_j, T* residual) const {
    for (int k = 0; k < 3; ++k) residual[k] = T(inv_sigma_) * (v_j[k] - T(a_) * v_i[k]);
    return true;
  }

  static ceres::CostFunction* Create(double dt_s, double sigma_m_s, double tau_s) {
    return new ceres::AutoDiffCostFunction<VelocityGaussMarkovFactor, 3, 3, 3>(
        new VelocityGaussMarkovFactor(dt_s, sigma_m_s, tau_s));
  }

 private:
  double a_ = 0.0, inv_sigma_ = 0.0;
};

// Prior that a wall plane is vertical: r = n_z / σ on its unit normal n (W,
// z up). 1 residual; parameter n.
class VerticalPlanePrior {
 public:
  explicit VerticalPlanePrior(double sigma_rad) : inv_sigma_(1.0 / sigma_rad) {
    FEELER_ESTIMATION_CHECK(sigma_rad > 0, "vertical plane prior std must be > 0");
  }
  template <typename T>
  bool operator()(const T* n, T* residual) const {
    residual[0] = T(inv_sigma_) * n[2];
    return true;
  }
  static ceres::CostFunction* Create(double sigma_rad) {
    return new ceres::AutoDiffCostFunction<VerticalPlanePrior, 1, 3>(
        new VerticalPlanePrior(sigma_rad));
  }

 private:
  double inv_sigma_;
};

}  // namespace feeler::estimation::internal
