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
#include <limits>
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

// The chord angle ψ of ElasticaChordFromLinear at a double ψ_lin and its
// derivative dψ/dψ_lin (1 / the table's local slope; 1 where the template
// returns ψ_lin as it is): the same numbers as the Jet's parts.
inline double ElasticaChordAndDerivative(const model::ElasticaTable& table,
                                         double psi_lin, double* dpsi_dlin) {
  *dpsi_dlin = 1.0;
  if (!(std::abs(psi_lin) < 0.9 * table.max_psi())) return psi_lin;
  const double x = table.ChordAngleFromMomentRatio(3.0 * psi_lin);
  constexpr double kStep = 1e-5;  // as ElasticaChordFromLinear
  const double slope =
      (table.MomentRatio(x + kStep) - table.MomentRatio(x - kStep)) / (6.0 * kStep);
  if (!(slope > 0.5)) return psi_lin;
  *dpsi_dlin = 1.0 / slope;
  return x;
}

// Contact of the tip sphere with a wall patch (as ContactFactor, factors.h)
// with the calibration states: at the frame's stamped instant t, Δt after
// keyframe i, the pose propagated by the IMU (R_t, p_t, v_t); the true
// instant is t − τ, so
//
//   R = R_t Exp(−ω_B τ),  p = p_t − v_t τ        (first order in τ)
//   θ = θ̃ − δθ,  ψ = g⁻¹((ψ̃ − b(t) / c) / s),  b(t) = (1 − w) b_a + w b_b
//   p_WT = p + R (p_BA + Rz(θ) p_AT(ψ))          (model::MeasurementModel)
//   r_c  = ( nᵀ (p_WT − o) − d − r ) / σ_c
//
// where d is the plane's offset at the patch's centre o
// (CalibratedContactInputs::patch_centre_W): a patch touched along one line
// turns about that line, and with the offset at W's origin that rotation is
// a curved valley of (n, d), d = n(φ)ᵀ o with |o| ≈ 1 m, which the
// Gauss–Newton steps cut across (calib_yaw, time offset: 32–50 iterations at
// a trust region of ~1e5, the actual decrease 0.6 of the model's at every
// step); about o it is a turn of n at d fixed. ω_B is the gyro at t less
// b_g, c the configured stiffness (N·m/rad), ψ̃ = Γ̃ / c, g(ψ) = Γ(ψ) / c the
// model's moment (the elastica's with its chord, ElasticaChordFromLinear; ψ
// itself otherwise). 1 residual; parameters q_i, p_i, v_i, b_i, n, d,
// contact (3), b_a, b_b.
//
// CalibratedContactResidual is the templated functor (automatic
// differentiation: the reference); CalibratedContactFactor the same residual
// with analytic Jacobians (the solver's: the Jet of the 25 parameters cost
// ~20 % of a calibrating solve). With p_BT = p_BA + Rz(θ) p_AT(ψ) and its
// derivatives ∂p_BT/∂θ, ∂p_BT/∂ψ (the model's templated code on a Jet of θ
// and ψ), E = Exp(u), u = −τ ω_B, R_iΔv the velocity's preintegrated part and
// the rotations perturbed in W (Ceres' quaternion tangent δ = φ/2; M and P as
// in PropagatedPose, factors.h):
//   ∂r/∂δ_i = −2 nᵀ [R_iΔp − τ R_iΔv + R p_BT]× / σ,  ∂r/∂p_i = nᵀ / σ,
//   ∂r/∂v_i = (Δt − τ) nᵀ / σ,
//   ∂r/∂b_g = nᵀ (R_i ∂Δp/∂b_g − τ R_i ∂Δv/∂b_g − R_t [E p_BT]× M
//                 − τ R [p_BT]× J_r(u)) / σ      (ω_B = ω̃ − b_g),
//   ∂r/∂b_a = nᵀ R_i (∂Δp/∂b_a − τ ∂Δv/∂b_a) / σ,
//   ∂r/∂d = −1 / σ,  ∂r/∂δθ = −nᵀ R ∂p_BT/∂θ / σ,  ∂r/∂n = (p_WT − o)ᵀ / σ,
//   ∂r/∂s = −nᵀ R ∂p_BT/∂ψ ψ' ψ_lin / (s σ),  ∂r/∂τ = −nᵀ (v_t + R [ω_B]× p_BT) / σ,
//   ∂r/∂b_a,b = −nᵀ R ∂p_BT/∂ψ ψ' (1 − w, w) / (c s σ),
// ψ' = dψ/dψ_lin (ElasticaChordAndDerivative). Equal to the functor's
// (calibration_factors_test.cc).

// One contact frame's inputs of the calibrated contact factor: the
// preintegration from keyframe i to the frame (not null, read at
// construction), the model (not null, outlives the factor), p_BA, the gyro
// ω̃_B at the frame, its motor angle θ̃ and chord angle ψ (rad), the configured
// stiffness c (N·m/rad, > 0), the later knot's weight w, the tip radius and
// σ_c (m, > 0), the patch's centre.
struct CalibratedContactInputs {
  const ImuPreintegration* to_sample = nullptr;
  const model::MeasurementModel* model = nullptr;
  Eigen::Vector3d p_BA = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_B = Eigen::Vector3d::Zero();
  double theta = 0.0;
  double psi = 0.0;
  double stiffness_N_m_rad = 0.0;
  double knot_weight = 0.0;
  double radius_m = 0.0;
  double sigma_m = 0.0;
  /// The patch's centre o (W): its offset block d is the plane's offset at o,
  /// nᵀ(p − o) = d (zero: at W's origin).
  Eigen::Vector3d patch_centre_W = Eigen::Vector3d::Zero();
};

class CalibratedContactResidual {
 public:
  explicit CalibratedContactResidual(const CalibratedContactInputs& in)
      : delta_(ToSample(in)),
        model_(in.model),
        p_BA_(in.p_BA),
        gyro_B_(in.gyro_B),
        theta_(in.theta),
        psi_(in.psi),
        inv_c_(1.0 / in.stiffness_N_m_rad),
        w_(in.knot_weight),
        radius_m_(in.radius_m),
        inv_sigma_m_(1.0 / in.sigma_m),
        centre_(in.patch_centre_W),
        elastica_(in.model != nullptr && in.model->parameters().chord ==
                                             model::MeasurementModel::Chord::kElastica
                      ? &model::SharedElasticaTable()
                      : nullptr) {
    FEELER_ESTIMATION_CHECK(
        in.model != nullptr && in.sigma_m > 0 && in.stiffness_N_m_rad > 0,
        "contact factor needs a model, stiffness > 0 and noise > 0");
    // psi is the frame's chord angle (model::RodStatics::DeflectionFromMoment);
    // the calibration acts on the moment, ψ̃ = Γ̃ / c.
    if (elastica_ != nullptr) psi_ = elastica_->MomentRatio(in.psi) / 3.0;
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
    residual[0] =
        T(inv_sigma_m_) * (n_W.dot(p_WT - centre_.cast<T>()) - d[0] - T(radius_m_));
    return true;
  }

  /// The functor under automatic differentiation (the reference of the
  /// analytic CalibratedContactFactor).
  static ceres::CostFunction* CreateAutoDiff(const CalibratedContactInputs& in) {
    return new ceres::AutoDiffCostFunction<CalibratedContactResidual, 1, 4, 3, 3, 6, 3, 1,
                                           3, 1, 1>(new CalibratedContactResidual(in));
  }

 protected:
  static const ImuPreintegration& ToSample(const CalibratedContactInputs& in) {
    FEELER_ESTIMATION_CHECK(in.to_sample != nullptr,
                            "contact factor needs a preintegration");
    return *in.to_sample;
  }

  PreintegratedDelta delta_;
  const model::MeasurementModel* model_;
  Eigen::Vector3d p_BA_, gyro_B_;
  double theta_, psi_, inv_c_, w_, radius_m_, inv_sigma_m_;
  Eigen::Vector3d centre_;
  const model::ElasticaTable* elastica_;
};

class CalibratedContactFactor
    : public ceres::SizedCostFunction<1, 4, 3, 3, 6, 3, 1, 3, 1, 1> {
 public:
  explicit CalibratedContactFactor(const CalibratedContactInputs& in) : r_(in) {}

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    return r_.Evaluate(x, residual, jacobians);
  }

  static ceres::CostFunction* Create(const CalibratedContactInputs& in) {
    return new CalibratedContactFactor(in);
  }

 private:
  // The functor's members with the analytic evaluation.
  struct Analytic : CalibratedContactResidual {
    using CalibratedContactResidual::CalibratedContactResidual;
    bool Evaluate(double const* const* x, double* residual, double** jacobians) const {
      using common::so3::Skew;
      using Eigen::Matrix3d;
      using Eigen::Vector3d;
      const PropagatedPose pose(delta_, x[0], x[1], x[2], x[3]);
      const double* b = x[3];
      const double* cal = x[6];
      const Vector3d dbg(b[0] - delta_.bg[0], b[1] - delta_.bg[1], b[2] - delta_.bg[2]);
      const Vector3d dba(b[3] - delta_.ba[0], b[4] - delta_.ba[1], b[5] - delta_.ba[2]);
      const double t = delta_.dt_s, tau = cal[2], s = cal[1];
      const Vector3d R_i_dv =
          pose.R_i * (delta_.dv + delta_.dv_dbg * dbg + delta_.dv_dba * dba);
      const Vector3d v_t = Vector3d(x[2][0], x[2][1], x[2][2]) +
                           Vector3d(0.0, 0.0, -kGravity_m_s2) * t + R_i_dv;
      const Vector3d w_B = gyro_B_ - Vector3d(b[0], b[1], b[2]);
      const Vector3d u = -tau * w_B;
      const Matrix3d E = common::so3::ExpMatrix<double>(u);
      const Matrix3d R = pose.R_t * E;
      const double theta = theta_ - cal[0];
      const double bias = (1.0 - w_) * x[7][0] + w_ * x[8][0];
      const double psi_lin = (psi_ - bias * inv_c_) / s;
      double dpsi = 1.0;
      const double psi = elastica_ != nullptr
                             ? ElasticaChordAndDerivative(*elastica_, psi_lin, &dpsi)
                             : psi_lin;
      // p_BT and its derivatives in θ and ψ.
      using Jet2 = ceres::Jet<double, 2>;
      const Eigen::Matrix<Jet2, 3, 1> p_BT_j = model_->TipPositionInW<Jet2>(
          Eigen::Matrix<Jet2, 3, 3>::Identity(), Eigen::Matrix<Jet2, 3, 1>::Zero(),
          p_BA_.cast<Jet2>(), Jet2(theta, 0), Jet2(psi, 1));
      Vector3d p_BT, dp_dtheta, dp_dpsi;
      for (int a = 0; a < 3; ++a) {
        p_BT[a] = p_BT_j[a].a;
        dp_dtheta[a] = p_BT_j[a].v[0];
        dp_dpsi[a] = p_BT_j[a].v[1];
      }
      const Vector3d R_p_BT = R * p_BT;
      const Vector3d p_WT = pose.p_t - tau * v_t + R_p_BT;
      const Eigen::Map<const Vector3d> n(x[4]);
      const Vector3d p_CT = p_WT - centre_;  // the tip from the patch's centre
      residual[0] = inv_sigma_m_ * (n.dot(p_CT) - x[5][0] - radius_m_);
      if (!std::isfinite(residual[0])) return false;
      if (jacobians == nullptr) return true;
      const Eigen::RowVector3d n_s = inv_sigma_m_ * n.transpose();
      if (jacobians[0]) {
        const Eigen::RowVector3d J =
            n_s * (-2.0 * Skew<double>(pose.R_i_dp - tau * R_i_dv + R_p_BT));
        Eigen::Map<Eigen::Matrix<double, 1, 4>> J_q(jacobians[0]);
        J_q = J * pose.P.transpose();
      }
      using MapRow3 = Eigen::Map<Eigen::RowVector3d>;
      if (jacobians[1]) MapRow3{jacobians[1]} = n_s;
      if (jacobians[2]) MapRow3{jacobians[2]} = n_s * (t - tau);
      if (jacobians[3]) {
        Eigen::Map<Eigen::Matrix<double, 1, 6>> J(jacobians[3]);
        J.head<3>() =
            n_s * (pose.R_i * (delta_.dp_dbg - tau * delta_.dv_dbg) -
                   pose.R_t * Skew<double>(E * p_BT) * pose.M -
                   tau * R * Skew<double>(p_BT) * common::so3::RightJacobian<double>(u));
        J.tail<3>() = n_s * pose.R_i * (delta_.dp_dba - tau * delta_.dv_dba);
      }
      if (jacobians[4]) MapRow3{jacobians[4]} = inv_sigma_m_ * p_CT.transpose();
      if (jacobians[5]) jacobians[5][0] = -inv_sigma_m_;
      const double r_psi = (n_s * (R * dp_dpsi)).value() * dpsi;  // ∂r/∂ψ_lin
      if (jacobians[6]) {
        jacobians[6][0] = -(n_s * (R * dp_dtheta)).value();
        jacobians[6][1] = -r_psi * psi_lin / s;
        jacobians[6][2] = -(n_s * (v_t + R * w_B.cross(p_BT))).value();
      }
      if (jacobians[7]) jacobians[7][0] = -r_psi * inv_c_ / s * (1.0 - w_);
      if (jacobians[8]) jacobians[8][0] = -r_psi * inv_c_ / s * w_;
      return true;
    }
  };
  Analytic r_;
};

// A keyframe's motion-capture samples with the lever arm a parameter block
// (MocapFactor::WithLeverArmBlock) and its depth samples, stacked into one
// residual block and handed to the solver as their Gauss–Newton square root,
// as KeyframeMeasurementsFactor and CompressedKeyframeFactor (factors.h) do
// without the lever arm: parameters q_i, p_i, v_i, b_i, p_BM; the stack's
// Jacobian J (m × 18 over the tangents of q, p, v, b and p_BM; the depth
// parts' lever-arm columns zero) and residual r (each part robust above its
// Huber scale, the exact r' = w(s) r and J' = w J + 2 w'(s) r rᵀ J of
// KeyframeMeasurementsFactor) give
//
//   r' = ( y, √(‖r‖² − ‖y‖²) ),  J' = ( R ; 0 ),  RᵀR = JᵀJ,  Rᵀy = Jᵀr,
//
// so the cost, gradient, Gauss–Newton matrix, Jacobi scaling, the
// Levenberg–Marquardt model and the covariances are those of the samples as
// their own blocks while no sample is beyond its Huber scale (beyond it the
// cost and gradient still agree; the Gauss–Newton matrix is the exact robust
// one here, Ceres' corrected one for separate blocks), with 19 residuals per
// keyframe in place of 6 per sample
// (40 s of calib_wall: 400 blocks in place of 4800). J' is not the derivative
// of r' (not for numeric Jacobian checks); without Jacobians r' = (‖r‖, 0, …).
// Owns its parts.
class LeverArmKeyframeFactor : public ceres::CostFunction {
 public:
  static constexpr int kTangent = 18;
  static constexpr int kMaxPartRows = 6;  // a motion-capture sample's
  LeverArmKeyframeFactor() {
    *mutable_parameter_block_sizes() = {4, 3, 3, 6, 3};
    set_num_residuals(kTangent + 1);
  }

  /// Appends a part on (q, p, v, b) or (q, p, v, b, p_BM); not null; robust
  /// above `huber_scale` (0: not robust).
  void Add(ceres::CostFunction* part, double huber_scale) {
    FEELER_ESTIMATION_CHECK(part != nullptr, "a keyframe part must not be null");
    const std::vector<int32_t>& sizes = part->parameter_block_sizes();
    const bool lever = sizes.size() == 5;
    FEELER_ESTIMATION_CHECK((sizes.size() == 4 || lever) && sizes[0] == 4 &&
                                sizes[1] == 3 && sizes[2] == 3 && sizes[3] == 6 &&
                                (!lever || sizes[4] == 3),
                            "a keyframe part takes the blocks q, p, v, b [, p_BM]");
    FEELER_ESTIMATION_CHECK(huber_scale >= 0, "Huber scale must be >= 0");
    FEELER_ESTIMATION_CHECK(part->num_residuals() <= kMaxPartRows,
                            "a keyframe part has at most 6 residuals");
    parts_.emplace_back(part);
    lever_.push_back(lever);
    scales_.push_back(huber_scale);
    offsets_.push_back(rows_);
    rows_ += part->num_residuals();
  }
  bool empty() const { return parts_.empty(); }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    using RowMajor =
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const int m = rows_;
    // The stack's rows in buffers kept per thread, grown to the largest
    // stack, and the parts' Jacobians on the stack: no heap block per
    // evaluation (7 per part and 2 per keyframe before). The rows go to two
    // stacks (the order of the rows changes neither JᵀJ nor Jᵀr): the full
    // rows (m_f × 18) and the attitude rows (m_a × 6), those whose only
    // non-zero columns are q's and the gyro bias's (kAttitudeColumns: a
    // motion-capture sample's attitude residual below its Huber scale).
    thread_local std::vector<double> rf_buffer, jf_buffer, ra_buffer, ja_buffer;
    const bool jac = jacobians != nullptr;
    if (rf_buffer.size() < static_cast<size_t>(m)) {
      rf_buffer.resize(static_cast<size_t>(m));
      ra_buffer.resize(static_cast<size_t>(m));
    }
    if (jac && jf_buffer.size() < static_cast<size_t>(m) * kTangent) {
      jf_buffer.resize(static_cast<size_t>(m) * kTangent);
      ja_buffer.resize(static_cast<size_t>(m) * kAttitudeColumns);
    }
    Eigen::Map<Eigen::Matrix<double, kTangent + 1, 1>> out(residual);
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
    if (jac) manifold_.PlusJacobian(x[0], P.data());
    double part_jacobians[5][kMaxPartRows * 6];
    Eigen::Matrix<double, kMaxPartRows, kTangent, Eigen::RowMajor> Jl;
    Eigen::Matrix<double, kMaxPartRows, 1> rl;
    int mf = 0, ma = 0;  // the full and the attitude rows so far
    for (size_t i = 0; i < parts_.size(); ++i) {
      const int mi = parts_[i]->num_residuals();
      const int nb = lever_[i] ? 5 : 4;
      double* Jp[5] = {nullptr, nullptr, nullptr, nullptr, nullptr};
      if (jac)
        for (int b = 0; b < nb; ++b) Jp[b] = part_jacobians[b];
      if (!parts_[i]->Evaluate(x, rl.data(), jac ? Jp : nullptr)) return false;
      auto ri = rl.head(mi);
      auto rows = Jl.topRows(mi);
      if (jac) {
        using PartMap = Eigen::Map<const RowMajor>;
        rows.leftCols<3>().noalias() = PartMap(Jp[0], mi, 4) * P;
        rows.middleCols<3>(3) = PartMap(Jp[1], mi, 3);
        rows.middleCols<3>(6) = PartMap(Jp[2], mi, 3);
        rows.middleCols<6>(9) = PartMap(Jp[3], mi, 6);
        if (nb == 5)
          rows.rightCols<3>() = PartMap(Jp[4], mi, 3);
        else
          rows.rightCols<3>().setZero();
      }
      HuberPartWeights h;
      if (HuberPartWeight(ri.squaredNorm(), scales_[i], &h)) {
        if (jac) HuberPartJacobian(h, ri, rows);
        ri *= h.w;
      }
      for (int k = 0; k < mi; ++k) {
        if (jac && IsAttitudeRow(Jl.row(k))) {
          for (int c = 0; c < kAttitudeColumns; ++c)
            ja_buffer[static_cast<size_t>(c * m + ma)] = Jl(k, kAttitudeColumn[c]);
          ra_buffer[static_cast<size_t>(ma++)] = rl[k];
          continue;
        }
        if (jac)
          for (int c = 0; c < kTangent; ++c)
            jf_buffer[static_cast<size_t>(c * m + mf)] = Jl(k, c);
        rf_buffer[static_cast<size_t>(mf++)] = rl[k];
      }
    }
    const Eigen::Map<const Eigen::VectorXd> rf(rf_buffer.data(), mf),
        ra(ra_buffer.data(), ma);
    if (!jac) {
      out.setZero();
      out[0] = rf.norm();
      return std::isfinite(out[0]);
    }
    const StackMap Jf(jf_buffer.data(), mf, kTangent, Eigen::OuterStride<>(m));
    const AttitudeMap Ja(ja_buffer.data(), ma, kAttitudeColumns, Eigen::OuterStride<>(m));
    Matrix18 R;
    out.setZero();
    if (!SquareRootByCholesky(Jf, rf, Ja, ra, &R, &out)) {
      // The whole stack (the attitude rows in their columns) to the QR, in
      // buffers kept per thread as the stacks' are.
      thread_local std::vector<double> qj_buffer, qr_buffer;
      const size_t n = static_cast<size_t>(mf + ma);
      if (qr_buffer.size() < n) {
        qr_buffer.resize(n);
        qj_buffer.resize(n * kTangent);
      }
      Eigen::Map<TangentJacobian> Jt(qj_buffer.data(), mf + ma, kTangent);
      Eigen::Map<Eigen::VectorXd> r(qr_buffer.data(), mf + ma);
      Jt.setZero();
      Jt.topRows(mf) = Jf;
      r.head(mf) = rf;
      for (int c = 0; c < kAttitudeColumns; ++c)
        Jt.col(kAttitudeColumn[c]).tail(ma) = Ja.col(c);
      r.tail(ma) = ra;
      SquareRootByQr(Jt, r, &R, &out);
    }
    if (!out.allFinite() || !R.allFinite()) return false;
    // Ambient Jacobians: the solver takes J_q P (P has orthonormal columns).
    using Map = Eigen::Map<RowMajor>;
    if (jacobians[0]) {
      Map Jq(jacobians[0], kTangent + 1, 4);
      Jq.topRows<kTangent>().noalias() = R.leftCols<3>() * P.transpose();
      Jq.bottomRows<1>().setZero();
    }
    static constexpr int kOffset[5] = {0, 3, 6, 9, 15}, kSize[5] = {3, 3, 3, 6, 3};
    for (int b = 1; b < 5; ++b) {
      if (!jacobians[b]) continue;
      Map Jb(jacobians[b], kTangent + 1, kSize[b]);
      Jb.topRows<kTangent>() = R.middleCols(kOffset[b], kSize[b]);
      Jb.bottomRows<1>().setZero();
    }
    return true;
  }

  // The two ways to the square root (public for the tests' checks).
  using TangentJacobian = Eigen::Matrix<double, Eigen::Dynamic, kTangent>;
  using Matrix18 = Eigen::Matrix<double, kTangent, kTangent>;
  using Out = Eigen::Map<Eigen::Matrix<double, kTangent + 1, 1>>;

  // From the normal equations, H = JᵀJ = LLᵀ: R = Lᵀ, y = L⁻¹ Jᵀ r, the last
  // entry √(‖r‖² − ‖y‖²), as CompressedKeyframeFactor::SquareRootByCholesky
  // (171 dot products of the stack's columns in place of 18 Householder
  // reflections of the m × 18 stack and Qᵀ r). Within one 0.1 s keyframe the
  // lever-arm columns (R(t) / σ_p in the position rows) are the position,
  // velocity and accelerometer-bias columns to second order in the turn ωΔt,
  // so the last pivots are ∝ (ωΔt)⁶ of their diagonal: below the 1e-8 that
  // CompressedKeyframeFactor asks for, and the QR took nearly every keyframe
  // (BM_BatchSmootherCalibration/1's profile: the QR ≈ 14 % of the process
  // with that test, 0.02 % with this one).
  // What the solver uses of the square root is J'ᵀJ' = RᵀR and J'ᵀr' = Rᵀy
  // (it forms the normal equations from them), not y itself, and Cholesky is
  // backward stable: RᵀR = H + E with |E_ij| ≤ γ √(H_ii H_jj) (γ ≈ 19 ε for
  // 18 columns), the rounding the solver commits forming H from the samples'
  // own rows; L y = g is solved backward stably, so Rᵀy = g to the same
  // order. A small pivot makes y inaccurate, not those products. So the
  // pivot need only be resolved above rounding: L_ii² ≥ 64 ε H_ii (a pivot
  // is the squared distance of column i from the span of those before it,
  // computed with an error of a few ε H_ii); false (leaving *R, *out to the
  // QR) below it or when the factorisation fails. The cost ‖y‖² + (‖r‖² −
  // ‖y‖²)₊ = max(‖r‖², ‖y‖²) is then ‖r‖² to y's relative error, at most
  // ≈ ε / √(64 ε) = √ε / 8 ≈ 2e-9 at the pivot floor: far below the solve's
  // function tolerance (1e-4 of the cost).
  static bool SquareRootByCholesky(const Eigen::Ref<const TangentJacobian>& Jt,
                                   const Eigen::Ref<const Eigen::VectorXd>& r,
                                   Matrix18* R, Out* out) {
    if (Jt.rows() < kTangent) return false;
    constexpr double kMinPivot = 64.0 * std::numeric_limits<double>::epsilon();
    Matrix18 H;
    for (int j = 0; j < kTangent; ++j)
      for (int i = j; i < kTangent; ++i) H(i, j) = Jt.col(i).dot(Jt.col(j));
    const Eigen::Matrix<double, kTangent, 1> diag = H.diagonal();
    Eigen::LLT<Eigen::Ref<Matrix18>, Eigen::Lower> llt(H);  // in place
    if (llt.info() != Eigen::Success) return false;
    for (int i = 0; i < kTangent; ++i)
      if (!(H(i, i) * H(i, i) >= kMinPivot * diag[i])) return false;
    Eigen::Matrix<double, kTangent, 1> y = Jt.transpose() * r;
    H.triangularView<Eigen::Lower>().solveInPlace(y);
    const double rest = r.squaredNorm() - y.squaredNorm();
    *R = H.transpose().triangularView<Eigen::Upper>();
    out->head<kTangent>() = y;
    (*out)[kTangent] = std::sqrt(std::max(0.0, rest));
    return true;
  }

  // The attitude rows: their only non-zero columns are q's (0–2) and the
  // gyro bias's (9–11): a motion-capture sample's attitude residual
  // (MocapFactor) below its Huber scale, half of a keyframe's rows. Their
  // share of H is a 6 × 6 block: 21 column products in place of 171 (the
  // normal matrix of 12 samples and 3 depth rows 2.1 → 1.2 µs; the Jacobian
  // evaluation of BM_BatchSmootherCalibration/1 3.9 → 3.6–3.7 ms).
  static constexpr int kAttitudeColumns = 6;
  static constexpr int kAttitudeColumn[kAttitudeColumns] = {0, 1, 2, 9, 10, 11};
  template <typename Row>
  static bool IsAttitudeRow(const Row& row) {
    return (row.template segment<6>(3).array() == 0.0).all() &&
           (row.template segment<6>(12).array() == 0.0).all();
  }
  using StackMap = Eigen::Map<const TangentJacobian, 0, Eigen::OuterStride<>>;
  using AttitudeMap =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, kAttitudeColumns>, 0,
                 Eigen::OuterStride<>>;

  // SquareRootByCholesky of the stack (Jf ; Ja in the attitude columns),
  // (rf ; ra): the same H = JfᵀJf + Σ JaᵀJa and Jᵀr to rounding (the sums
  // in another order), the same pivot test.
  static bool SquareRootByCholesky(
      const Eigen::Ref<const TangentJacobian, 0, Eigen::OuterStride<>>& Jf,
      const Eigen::Ref<const Eigen::VectorXd>& rf,
      const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, kAttitudeColumns>, 0,
                       Eigen::OuterStride<>>& Ja,
      const Eigen::Ref<const Eigen::VectorXd>& ra, Matrix18* R, Out* out) {
    if (Jf.rows() + Ja.rows() < kTangent) return false;
    constexpr double kMinPivot = 64.0 * std::numeric_limits<double>::epsilon();
    Matrix18 H;
    for (int j = 0; j < kTangent; ++j)
      for (int i = j; i < kTangent; ++i) H(i, j) = Jf.col(i).dot(Jf.col(j));
    Eigen::Matrix<double, kTangent, 1> y = Jf.transpose() * rf;
    if (Ja.rows() > 0) {
      for (int j = 0; j < kAttitudeColumns; ++j) {
        for (int i = j; i < kAttitudeColumns; ++i)
          H(kAttitudeColumn[i], kAttitudeColumn[j]) += Ja.col(i).dot(Ja.col(j));
        y[kAttitudeColumn[j]] += Ja.col(j).dot(ra);
      }
    }
    const Eigen::Matrix<double, kTangent, 1> diag = H.diagonal();
    Eigen::LLT<Eigen::Ref<Matrix18>, Eigen::Lower> llt(H);  // in place
    if (llt.info() != Eigen::Success) return false;
    for (int i = 0; i < kTangent; ++i)
      if (!(H(i, i) * H(i, i) >= kMinPivot * diag[i])) return false;
    H.triangularView<Eigen::Lower>().solveInPlace(y);
    const double rest = rf.squaredNorm() + ra.squaredNorm() - y.squaredNorm();
    *R = H.transpose().triangularView<Eigen::Upper>();
    out->head<kTangent>() = y;
    (*out)[kTangent] = std::sqrt(std::max(0.0, rest));
    return true;
  }

  // Householder QR, Jt = Q (R; 0): y = (Qᵀ r)_{0..17}, and the rest of Qᵀ r
  // gives ‖r‖² − ‖y‖² without cancellation; any rank and any m. Overwrites
  // Jt and r.
  static void SquareRootByQr(Eigen::Ref<TangentJacobian> Jt,
                             Eigen::Ref<Eigen::VectorXd> r, Matrix18* R, Out* out) {
    const int m = static_cast<int>(Jt.rows());
    Eigen::HouseholderQR<Eigen::Ref<TangentJacobian>> qr(Jt);
    r.applyOnTheLeft(qr.householderQ().transpose());
    const int k = std::min(m, kTangent);
    R->setZero();
    R->topRows(k) = Jt.topRows(k).triangularView<Eigen::Upper>();
    out->setZero();
    out->head(k) = r.head(k);
    (*out)[kTangent] = r.tail(m - k).norm();
  }

 private:
  std::vector<std::unique_ptr<ceres::CostFunction>> parts_;
  std::vector<bool> lever_;
  std::vector<double> scales_;
  std::vector<int> offsets_;
  int rows_ = 0;
  ceres::EigenQuaternionManifold manifold_;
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
  /// the whole problem at the solution (H = JᵀJ, the calibration columns
  /// last): Σ_cc from H⁻¹'s last columns. `chain`: the keyframes' blocks in
  /// time order, every residual on one keyframe or two consecutive ones
  /// (the smoother's IMU chain); with it (and CovarianceMethod::kSchur) the
  /// keyframes are eliminated along the chain onto the few other columns
  /// (SchurCovariance, calibration.cc), without it H is factored whole by a
  /// sparse LDLT.
  void Finish(ceres::Problem* problem, const std::vector<std::vector<double*>>& chain,
              CalibrationResult* out) const;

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
