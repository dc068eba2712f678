// Ceres residuals and blocks of the self-calibration states
// (feeler/estimation/calibration.h), src-private: Ceres stays in src/.
//
// Blocks (owned by CalibrationProblem, added to the smoother's problem):
//   contact  (δθ rad, s, τ s): encoder zero offset, stiffness scale c_true/c
//            and the haptic stream's extra delay; ceres::SubsetManifold holds
//            the states that are not estimated at their prior (δθ 0, s 1, τ 0).
//   lever    p_BM (m, in B).
//   knots    the Mz zero b_k (N·m) at knot instants, linear in between; a
//            random walk between consecutive knots.
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <memory>
#include <unordered_map>
#include <vector>

#include "estimation/factors.h"
#include "feeler/estimation/calibration.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/model/elastica.h"
#include "feeler/model/measurement_model.h"
#include "feeler/model/rod.h"
#include "feeler/model/scalar.h"

namespace feeler::estimation::internal {

// The chord angle ψ whose elastica base moment is c ψ_lin (Γ L / EI = 3 ψ_lin):
// the inverse of model::RodStatics::MomentFromDeflection with the elastica,
// which the configured rod (large_deflection, chord kElastica) and the
// simulator's share. The elastica stiffens, Γ / (c ψ) ≈ 1 + 0.15 ψ²
// (calib_wall's truth: +0.26 % at ψ 0.1–0.15 rad, +0.9 % at 0.2–0.3), which a
// stiffness scale taking ψ = Γ / c absorbed as +0.9 % on clean logs. The
// table's exact inverse at the scalar part; a Jet's derivative through the
// table's local slope. |ψ_lin| beyond the table's range is returned as it is.
template <typename T>
T ElasticaChordFromLinear(const model::ElasticaTable& table, const T& psi_lin) {
  const double y = model::ScalarPart(psi_lin);
  if (!(std::abs(y) < 0.9 * table.max_psi())) return psi_lin;
  const double x = table.ChordAngleFromMomentRatio(3.0 * y);
  constexpr double kStep = 1e-5;  // finite-difference step (rad), inside a segment
  const double slope =
      (table.MomentRatio(x + kStep) - table.MomentRatio(x - kStep)) / (6.0 * kStep);
  if (!(slope > 0.5)) return psi_lin;
  return T(x) + (psi_lin - T(y)) / slope;
}

// Contact of the tip sphere with a wall patch (as ContactFactor, factors.h)
// with the calibration states: at the frame's stamped instant t, Δt after
// keyframe i, the pose propagated by the IMU (R_t, p_t, v_t); the true
// instant is t − τ, so
//
//   R = R_t Exp(−ω_B τ),  p = p_t − v_t τ        (first order in τ)
//   θ = θ̃ − δθ,  ψ = g⁻¹((ψ̃ − b(t) / c) / s),  b(t) = (1 − w) b_a + w b_b
//   p_WT = p + R (p_BA + Rz(θ) p_AT(ψ))          (model::MeasurementModel)
//   r_c  = ( nᵀ p_WT − d − r ) / σ_c
//
// with ω_B the gyro at t less b_g, c the configured stiffness (N·m/rad), ψ̃ =
// Γ̃ / c, g(ψ) = Γ(ψ) / c the model's moment (the elastica's with its chord,
// ElasticaChordFromLinear; ψ itself otherwise). Automatic differentiation. 1 residual;
// parameters q_i, p_i, v_i, b_i, n, d, contact (3), b_a, b_b.
class CalibratedContactFactor {
 public:
  CalibratedContactFactor(const ImuPreintegration& to_sample,
                          const model::MeasurementModel* model,
                          const Eigen::Vector3d& p_BA, const Eigen::Vector3d& gyro_B,
                          double theta, double psi, double stiffness_N_m_rad,
                          double knot_weight, double radius_m, double sigma_m)
      : delta_(to_sample),
        model_(model),
        p_BA_(p_BA),
        gyro_B_(gyro_B),
        theta_(theta),
        psi_(psi),
        inv_c_(1.0 / stiffness_N_m_rad),
        w_(knot_weight),
        radius_m_(radius_m),
        inv_sigma_m_(1.0 / sigma_m),
        elastica_(model != nullptr && model->parameters().chord ==
                                          model::MeasurementModel::Chord::kElastica
                      ? &model::SharedElasticaTable()
                      : nullptr) {
    FEELER_ESTIMATION_CHECK(model != nullptr && sigma_m > 0 && stiffness_N_m_rad > 0,
                            "contact factor needs a model, stiffness > 0 and noise > 0");
    // psi is the frame's chord angle (model::RodStatics::DeflectionFromMoment);
    // the calibration acts on the moment, ψ̃ = Γ̃ / c.
    if (elastica_ != nullptr) psi_ = elastica_->MomentRatio(psi) / 3.0;
  }

  template <typename T>
  bool operator()(const T* q_i, const T* p_i, const T* v_i, const T* b_i, const T* n,
                  const T* d, const T* cal, const T* b_a, const T* b_b,
                  T* residual) const {
    Eigen::Quaternion<T> dq_c;
    Vec3<T> dv_c, dp_c;
    delta_.Corrected(b_i, &dq_c, &dv_c, &dp_c);
    const Eigen::Map<const Eigen::Quaternion<T>> qi(q_i);
    const Eigen::Map<const Vec3<T>> pi(p_i), vi(v_i);
    const T t(delta_.dt_s);
    const Vec3<T> g(T(0), T(0), T(-kGravity_m_s2));
    const Eigen::Quaternion<T> q_t = qi * dq_c;
    const Vec3<T> p_t = pi + vi * t + T(0.5) * g * t * t + qi * dp_c;
    const Vec3<T> v_t = vi + g * t + qi * dv_c;
    const T tau = cal[2];
    const Vec3<T> w_B(T(gyro_B_[0]) - b_i[0], T(gyro_B_[1]) - b_i[1],
                      T(gyro_B_[2]) - b_i[2]);
    const Eigen::Quaternion<T> q_s = q_t * QuatExp<T>(-tau * w_B);
    const Vec3<T> p_s = p_t - tau * v_t;
    const T theta = T(theta_) - cal[0];
    const T bias = (T(1.0 - w_)) * b_a[0] + T(w_) * b_b[0];
    T psi = (T(psi_) - bias * T(inv_c_)) / cal[1];
    if (elastica_ != nullptr) psi = ElasticaChordFromLinear(*elastica_, psi);
    const Vec3<T> p_WT = model_->TipPositionInW<T>(q_s.toRotationMatrix(), p_s,
                                                   p_BA_.cast<T>(), theta, psi);
    const Eigen::Map<const Vec3<T>> n_W(n);
    residual[0] = T(inv_sigma_m_) * (n_W.dot(p_WT) - d[0] - T(radius_m_));
    return true;
  }

  static ceres::CostFunction* Create(const ImuPreintegration& to_sample,
                                     const model::MeasurementModel* model,
                                     const Eigen::Vector3d& p_BA,
                                     const Eigen::Vector3d& gyro_B, double theta,
                                     double psi, double stiffness_N_m_rad,
                                     double knot_weight, double radius_m,
                                     double sigma_m) {
    return new ceres::AutoDiffCostFunction<CalibratedContactFactor, 1, 4, 3, 3, 6, 3, 1,
                                           3, 1, 1>(
        new CalibratedContactFactor(to_sample, model, p_BA, gyro_B, theta, psi,
                                    stiffness_N_m_rad, knot_weight, radius_m, sigma_m));
  }

 private:
  PreintegratedDelta delta_;
  const model::MeasurementModel* model_;
  Eigen::Vector3d p_BA_, gyro_B_;
  double theta_, psi_, inv_c_, w_, radius_m_, inv_sigma_m_;
  const model::ElasticaTable* elastica_;
};

// Gaussian prior on an N-vector block: r_k = (x_k − μ_k) / σ_k.
template <int N>
class VectorPrior {
 public:
  VectorPrior(const Eigen::Matrix<double, N, 1>& mean,
              const Eigen::Matrix<double, N, 1>& sigma)
      : mean_(mean), inv_sigma_(sigma.cwiseInverse()) {
    FEELER_ESTIMATION_CHECK((sigma.array() > 0).all(), "prior std must be > 0");
  }
  template <typename T>
  bool operator()(const T* x, T* residual) const {
    for (int k = 0; k < N; ++k) residual[k] = T(inv_sigma_[k]) * (x[k] - T(mean_[k]));
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Matrix<double, N, 1>& mean,
                                     const Eigen::Matrix<double, N, 1>& sigma) {
    return new ceres::AutoDiffCostFunction<VectorPrior, N, N>(
        new VectorPrior(mean, sigma));
  }

 private:
  Eigen::Matrix<double, N, 1> mean_, inv_sigma_;
};

// Random walk of the Mz zero between knots Δt apart: r = (b_b − b_a) / (σ_w √Δt).
class ScalarWalk {
 public:
  ScalarWalk(double dt_s, double walk) : inv_sigma_(1.0 / (walk * std::sqrt(dt_s))) {
    FEELER_ESTIMATION_CHECK(dt_s > 0 && walk > 0, "walk needs dt > 0 and density > 0");
  }
  template <typename T>
  bool operator()(const T* a, const T* b, T* residual) const {
    residual[0] = T(inv_sigma_) * (b[0] - a[0]);
    return true;
  }
  static ceres::CostFunction* Create(double dt_s, double walk) {
    return new ceres::AutoDiffCostFunction<ScalarWalk, 1, 1, 1>(
        new ScalarWalk(dt_s, walk));
  }

 private:
  double inv_sigma_;
};

// The calibration blocks of one solve: their storage (stable while the
// problem lives), priors, and the marginal covariance after the solve.
class CalibrationProblem {
 public:
  explicit CalibrationProblem(const CalibrationOptions& options);
  CalibrationProblem(const CalibrationProblem&) = delete;
  CalibrationProblem& operator=(const CalibrationProblem&) = delete;

  /// Adds the blocks, their priors and the bias walk over [t0_ns, t1_ns].
  void AddTo(ceres::Problem* problem, int64_t t0_ns, int64_t t1_ns);

  double* contact_block() { return contact_; }
  double* lever_block() { return lever_; }
  /// The knots either side of t_ns and the weight w of the later one.
  void KnotsAt(int64_t t_ns, double** b_a, double** b_b, double* w);

  /// A contact factor of tap `tap`: its residuals are clustered by tap in
  /// the sandwich covariance (Finish).
  void NoteContact(ceres::ResidualBlockId id, int tap);

  /// Values, marginal σ and observability into `out`, from the Jacobian of
  /// the whole problem at the solution (H = JᵀJ, the calibration columns last;
  /// Σ_cc from H⁻¹'s columns by a sparse LDLT).
  void Finish(ceres::Problem* problem, CalibrationResult* out) const;

 private:
  CalibrationOptions options_;
  double contact_[3] = {0.0, 1.0, 0.0};
  double lever_[3] = {0.0, 0.0, 0.0};
  std::vector<double> knots_;
  std::vector<int64_t> knot_stamps_ns_;
  std::unique_ptr<ceres::Manifold> contact_manifold_;
  std::unordered_map<ceres::ResidualBlockId, int> contact_clusters_;
  bool contact_added_ = false;
};

/// The gyro at t_ns, linear between samples (held at the ends); `imu` sorted.
Eigen::Vector3d GyroAt(const std::vector<ImuSample>& imu, int64_t t_ns);

}  // namespace feeler::estimation::internal
