// Ceres residuals of the body-state smoother (src-private: Ceres stays in src/).
//
// Parameter blocks of a keyframe i (estimation_types.h, KeyframeState):
//   q_i  R_WB as an Eigen quaternion (x, y, z, w), ceres::EigenQuaternionManifold
//        (Plus: q ⊕ δ = [cos|δ|, sin|δ| δ/|δ|] ⊗ q, a rotation of 2|δ| in W)
//   p_i  p_WB (m);  v_i  v_WB (m/s);  b_i  (b_g, b_a) (rad/s, m/s²), in B.
// Every functor is templated on the scalar for ceres::AutoDiffCostFunction,
// stores its measurement and square-root information, and has a static
// Create(...). g = (0, 0, −9.81) m/s².
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/rotation.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "estimation/check.h"
#include "feeler/common/so3.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/model/measurement_model.h"

namespace feeler::estimation::internal {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;

/// Quaternion of the rotation vector φ (templated Exp).
template <typename T>
Eigen::Quaternion<T> QuatExp(const Vec3<T>& phi) {
  const T aa[3] = {phi[0], phi[1], phi[2]};
  T q[4];  // w, x, y, z
  ceres::AngleAxisToQuaternion(aa, q);
  return Eigen::Quaternion<T>(q[0], q[1], q[2], q[3]);
}

/// Rotation vector of a unit quaternion, |φ| ≤ π (templated Log).
template <typename T>
Vec3<T> QuatLog(const Eigen::Quaternion<T>& q) {
  const T qa[4] = {q.w(), q.x(), q.y(), q.z()};
  Vec3<T> aa;
  ceres::QuaternionToAngleAxis(qa, aa.data());
  return aa;
}

/// The preintegrated measurements of an interval without their covariance:
/// what the factors need to correct them for a bias and predict a state.
struct PreintegratedDelta {
  explicit PreintegratedDelta(const ImuPreintegration& pre)
      : dt_s(pre.dt_s()),
        dq(Eigen::Quaterniond(pre.delta_R()).normalized()),
        dv(pre.delta_v()),
        dp(pre.delta_p()),
        dR_dbg(pre.dR_dbg()),
        dv_dbg(pre.dv_dbg()),
        dv_dba(pre.dv_dba()),
        dp_dbg(pre.dp_dbg()),
        dp_dba(pre.dp_dba()),
        bg(pre.linearisation_bias().gyro_rad_s),
        ba(pre.linearisation_bias().accel_m_s2) {}

  /// First-order bias correction (Forster eq. 44) for the bias block b.
  template <typename T>
  void Corrected(const T* b, Eigen::Quaternion<T>* q, Vec3<T>* v, Vec3<T>* p) const {
    const Vec3<T> dbg(b[0] - T(bg[0]), b[1] - T(bg[1]), b[2] - T(bg[2]));
    const Vec3<T> dba(b[3] - T(ba[0]), b[4] - T(ba[1]), b[5] - T(ba[2]));
    *q = dq.cast<T>() * QuatExp<T>(dR_dbg.cast<T>() * dbg);
    *v = dv.cast<T>() + dv_dbg.cast<T>() * dbg + dv_dba.cast<T>() * dba;
    *p = dp.cast<T>() + dp_dbg.cast<T>() * dbg + dp_dba.cast<T>() * dba;
  }

  /// The pose dt_s after keyframe i (eq. 35): R = R_i ΔR(b),
  /// p = p_i + v_i Δt + ½ g Δt² + R_i Δp(b).
  template <typename T>
  void PredictPose(const T* q_i, const T* p_i, const T* v_i, const T* b,
                   Eigen::Quaternion<T>* q_t, Vec3<T>* p_t) const {
    Eigen::Quaternion<T> dq_c;
    Vec3<T> dv_c, dp_c;
    Corrected(b, &dq_c, &dv_c, &dp_c);
    const Eigen::Map<const Eigen::Quaternion<T>> qi(q_i);
    const Eigen::Map<const Vec3<T>> pi(p_i), vi(v_i);
    const T t(dt_s);
    const Vec3<T> g(T(0), T(0), T(-kGravity_m_s2));
    *q_t = qi * dq_c;
    *p_t = pi + vi * t + T(0.5) * g * t * t + qi * dp_c;
  }

  double dt_s;
  Eigen::Quaterniond dq;
  Eigen::Vector3d dv, dp;
  Eigen::Matrix3d dR_dbg, dv_dbg, dv_dba, dp_dbg, dp_dba;
  Eigen::Vector3d bg, ba;
};

/// Upper-triangular U with Uᵀ U = Σ⁻¹ (so ‖U r‖² = rᵀ Σ⁻¹ r). Aborts when Σ
/// is not positive definite (zero noise: Options::IsValid refuses it).
template <int N>
Eigen::Matrix<double, N, N> SqrtInformation(const Eigen::Matrix<double, N, N>& cov) {
  const Eigen::Matrix<double, N, N> info =
      cov.ldlt().solve(Eigen::Matrix<double, N, N>::Identity());
  const Eigen::LLT<Eigen::Matrix<double, N, N>> llt(0.5 * (info + info.transpose()));
  FEELER_ESTIMATION_CHECK(llt.info() == Eigen::Success,
                          "covariance is not positive definite");
  return llt.matrixU();
}

/// The pose Δt after keyframe i (PreintegratedDelta::PredictPose, in double)
/// with what the analytic Jacobians need: R_t = R_i ΔR(b), p_t, R_i Δp(b),
/// M = J_r(∂ΔR/∂b_g δb_g) ∂ΔR/∂b_g (R_t → R_t Exp(M ε) for b_g → b_g + ε) and
/// P, the 4 × 3 Plus Jacobian of Ceres' quaternion manifold at q_i (the
/// tangent δ rotates by 2δ in W; P has orthonormal columns, so a tangent
/// Jacobian J lifts to the ambient J Pᵀ).
struct PropagatedPose {
  PropagatedPose(const PreintegratedDelta& d, const double* q_i, const double* p_i,
                 const double* v_i, const double* b) {
    const Eigen::Quaterniond qi =
        Eigen::Quaterniond(q_i[3], q_i[0], q_i[1], q_i[2]).normalized();
    R_i = qi.toRotationMatrix();
    const Eigen::Vector3d dbg(b[0] - d.bg[0], b[1] - d.bg[1], b[2] - d.bg[2]);
    const Eigen::Vector3d dba(b[3] - d.ba[0], b[4] - d.ba[1], b[5] - d.ba[2]);
    const Eigen::Vector3d phi = d.dR_dbg * dbg;
    R_t = R_i * d.dq.toRotationMatrix() * common::so3::ExpMatrix<double>(phi);
    M = common::so3::RightJacobian<double>(phi) * d.dR_dbg;
    R_i_dp = R_i * (d.dp + d.dp_dbg * dbg + d.dp_dba * dba);
    const double t = d.dt_s;
    p_t = Eigen::Vector3d(p_i[0], p_i[1], p_i[2]) +
          Eigen::Vector3d(v_i[0], v_i[1], v_i[2]) * t +
          0.5 * t * t * Eigen::Vector3d(0.0, 0.0, -kGravity_m_s2) + R_i_dp;
    static const ceres::EigenQuaternionManifold manifold;
    manifold.PlusJacobian(q_i, P.data());
  }
  Eigen::Matrix3d R_i, R_t, M;
  Eigen::Vector3d p_t, R_i_dp;
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
};

// IMU preintegration factor between keyframes i and j (Forster eq. 45):
//
//   r_ΔR = Log( ΔR(b_i)ᵀ R_iᵀ R_j )
//   r_Δv = R_iᵀ (v_j − v_i − g Δt) − Δv(b_i)
//   r_Δp = R_iᵀ (p_j − p_i − v_i Δt − ½ g Δt²) − Δp(b_i)
//
// with the first-order bias corrections, whitened by the square root of the
// inverse of the preintegrated covariance (δφ, δv, δp). 9 residuals;
// parameters q_i, p_i, v_i, b_i, q_j, p_j, v_j.
//
// Analytic Jacobians (automatic differentiation through the 26 parameters
// cost ~15 % of a batch solve). With E = ΔR(b_i)ᵀ R_iᵀ R_j = Exp(r_ΔR),
// a_v = v_j − v_i − g Δt, a_p = p_j − p_i − v_i Δt − ½ g Δt², the rotations
// perturbed in W (R → Exp(φ) R) and J_r⁻¹ = J_r⁻¹(r_ΔR):
//   ∂r_ΔR/∂φ_i = −J_r⁻¹ R_jᵀ,  ∂r_ΔR/∂φ_j = J_r⁻¹ R_jᵀ,
//   ∂r_ΔR/∂b_g = −J_r⁻¹ Eᵀ J_r(∂ΔR/∂b_g δb_g) ∂ΔR/∂b_g,
//   ∂r_Δv/∂φ_i = R_iᵀ [a_v]×,  ∂r_Δp/∂φ_i = R_iᵀ [a_p]×,
// the rest linear; Ceres' quaternion tangent δ is φ/2 (PropagatedPose).
class ImuFactor : public ceres::SizedCostFunction<9, 4, 3, 3, 6, 4, 3, 3> {
 public:
  explicit ImuFactor(const ImuPreintegration& pre)
      : delta_(pre), sqrt_information_(SqrtInformation<9>(pre.covariance())) {}

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    using Eigen::Matrix3d;
    using Eigen::Vector3d;
    const double *q_i = x[0], *p_i = x[1], *v_i = x[2], *b = x[3], *q_j = x[4],
                 *p_j = x[5], *v_j = x[6];
    const Matrix3d R_i = Eigen::Quaterniond(q_i[3], q_i[0], q_i[1], q_i[2])
                             .normalized()
                             .toRotationMatrix();
    const Matrix3d R_j = Eigen::Quaterniond(q_j[3], q_j[0], q_j[1], q_j[2])
                             .normalized()
                             .toRotationMatrix();
    const Vector3d dbg(b[0] - delta_.bg[0], b[1] - delta_.bg[1], b[2] - delta_.bg[2]);
    const Vector3d dba(b[3] - delta_.ba[0], b[4] - delta_.ba[1], b[5] - delta_.ba[2]);
    const Vector3d phi_b = delta_.dR_dbg * dbg;
    const Matrix3d dR_c = dR_ * common::so3::ExpMatrix<double>(phi_b);
    const Matrix3d E = dR_c.transpose() * R_i.transpose() * R_j;
    const double t = delta_.dt_s;
    const Vector3d g(0.0, 0.0, -kGravity_m_s2);
    const Vector3d a_v =
        Vector3d(v_j[0] - v_i[0], v_j[1] - v_i[1], v_j[2] - v_i[2]) - g * t;
    const Vector3d a_p = Vector3d(p_j[0] - p_i[0], p_j[1] - p_i[1], p_j[2] - p_i[2]) -
                         Vector3d(v_i[0], v_i[1], v_i[2]) * t - 0.5 * g * t * t;
    Eigen::Matrix<double, 9, 1> r;
    r.segment<3>(0) = common::so3::LogMatrix<double>(E);
    r.segment<3>(3) =
        R_i.transpose() * a_v - (delta_.dv + delta_.dv_dbg * dbg + delta_.dv_dba * dba);
    r.segment<3>(6) =
        R_i.transpose() * a_p - (delta_.dp + delta_.dp_dbg * dbg + delta_.dp_dba * dba);
    Eigen::Map<Eigen::Matrix<double, 9, 1>> out(residual);
    out = sqrt_information_ * r;
    if (!out.allFinite()) return false;
    if (jacobians == nullptr) return true;
    const Matrix3d Jr_inv =
        common::so3::InverseRightJacobian<double>(Vector3d(r.segment<3>(0)));
    const Matrix3d R_iT = R_i.transpose();
    using Mat93 = Eigen::Matrix<double, 9, 3>;
    using Map94 = Eigen::Map<Eigen::Matrix<double, 9, 4, Eigen::RowMajor>>;
    using Map93 = Eigen::Map<Eigen::Matrix<double, 9, 3, Eigen::RowMajor>>;
    using Map96 = Eigen::Map<Eigen::Matrix<double, 9, 6, Eigen::RowMajor>>;
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
    if (jacobians[0]) {
      Mat93 J;
      J.topRows<3>() = -2.0 * Jr_inv * R_j.transpose();
      J.middleRows<3>(3) = 2.0 * R_iT * common::so3::Skew<double>(a_v);
      J.bottomRows<3>() = 2.0 * R_iT * common::so3::Skew<double>(a_p);
      manifold_.PlusJacobian(q_i, P.data());
      Map94 J0(jacobians[0]);
      J0 = (sqrt_information_ * J) * P.transpose();
    }
    if (jacobians[1]) {  // p_i: r_Δp only
      Map93 J1(jacobians[1]);
      J1 = -sqrt_information_.rightCols<3>() * R_iT;
    }
    if (jacobians[2]) {  // v_i: r_Δv and r_Δp
      Map93 J2(jacobians[2]);
      J2 = -sqrt_information_.middleCols<3>(3) * R_iT -
           t * sqrt_information_.rightCols<3>() * R_iT;
    }
    if (jacobians[3]) {
      Eigen::Matrix<double, 9, 6> J;
      J.block<3, 3>(0, 0) = -Jr_inv * E.transpose() *
                            common::so3::RightJacobian<double>(phi_b) * delta_.dR_dbg;
      J.block<3, 3>(0, 3).setZero();
      J.block<3, 3>(3, 0) = -delta_.dv_dbg;
      J.block<3, 3>(3, 3) = -delta_.dv_dba;
      J.block<3, 3>(6, 0) = -delta_.dp_dbg;
      J.block<3, 3>(6, 3) = -delta_.dp_dba;
      Map96 J3(jacobians[3]);
      J3 = sqrt_information_ * J;
    }
    if (jacobians[4]) {
      manifold_.PlusJacobian(q_j, P.data());
      Map94 J4(jacobians[4]);
      J4 = (sqrt_information_.leftCols<3>() * (2.0 * Jr_inv * R_j.transpose())) *
           P.transpose();
    }
    if (jacobians[5]) {
      Map93 J5(jacobians[5]);
      J5 = sqrt_information_.rightCols<3>() * R_iT;
    }
    if (jacobians[6]) {
      Map93 J6(jacobians[6]);
      J6 = sqrt_information_.middleCols<3>(3) * R_iT;
    }
    return true;
  }

  static ceres::CostFunction* Create(const ImuPreintegration& pre) {
    return new ImuFactor(pre);
  }

 private:
  PreintegratedDelta delta_;
  Eigen::Matrix3d dR_ = delta_.dq.toRotationMatrix();
  Eigen::Matrix<double, 9, 9> sqrt_information_;
  ceres::EigenQuaternionManifold manifold_;
};

// Bias random walk between keyframes i and j, Δt apart:
//   r = diag(1/(σ_g √Δt) I₃, 1/(σ_a √Δt) I₃) (b_j − b_i),
// σ_g, σ_a the walk densities. 6 residuals; parameters b_i, b_j; analytic
// (constant) Jacobians.
class BiasWalkFactor : public ceres::SizedCostFunction<6, 6, 6> {
 public:
  BiasWalkFactor(double dt_s, const ImuNoise& noise) {
    FEELER_ESTIMATION_CHECK(dt_s > 0 && noise.gyro_bias_walk_rad_s2_sqrt_s > 0 &&
                                noise.accel_bias_walk_m_s3_sqrt_s > 0,
                            "bias walk needs dt > 0 and walk densities > 0");
    inv_sigma_g_ = 1.0 / (noise.gyro_bias_walk_rad_s2_sqrt_s * std::sqrt(dt_s));
    inv_sigma_a_ = 1.0 / (noise.accel_bias_walk_m_s3_sqrt_s * std::sqrt(dt_s));
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const double *b_i = x[0], *b_j = x[1];
    for (int k = 0; k < 6; ++k)
      residual[k] = (k < 3 ? inv_sigma_g_ : inv_sigma_a_) * (b_j[k] - b_i[k]);
    if (jacobians == nullptr) return true;
    for (int side = 0; side < 2; ++side) {
      if (!jacobians[side]) continue;
      Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> J(jacobians[side]);
      J.setZero();
      const double sign = side == 0 ? -1.0 : 1.0;
      for (int k = 0; k < 6; ++k) J(k, k) = sign * (k < 3 ? inv_sigma_g_ : inv_sigma_a_);
    }
    return true;
  }

  static ceres::CostFunction* Create(double dt_s, const ImuNoise& noise) {
    return new BiasWalkFactor(dt_s, noise);
  }

 private:
  double inv_sigma_g_ = 0.0, inv_sigma_a_ = 0.0;
};

// Motion-capture pose of M at its true instant t = stamp − latency, which
// lies Δt = t − t_i after keyframe i; the body pose there is the keyframe's
// propagated by the IMU preintegrated over [t_i, t] (PreintegratedDelta::
// PredictPose), and M is B offset by the lever arm p_BM (R_BM = I):
//
//   r_R = Log( R̃_WMᵀ R_WB(t) ) / σ_R        (attitude error in B, rad)
//   r_p = ( p_WB(t) + R_WB(t) p_BM − p̃_WM ) / σ_p
//
// 6 residuals; parameters q_i, p_i, v_i, b_i (v_i and b_i enter only through
// the propagation: their Jacobians are zero when Δt = 0). The IMU noise over
// Δt ≤ one keyframe interval (≲ 4e-5 m and 6e-5 rad at 0.1 s for the config's
// IMU) is neglected beside the motion capture's (1e-3 m, 2e-3 rad).
// The Jacobians are analytic (PropagatedPose above): these factors are the
// most numerous, and automatic differentiation through the propagation cost
// ~20× their residual.
//
// With a lever-arm block (WithLeverArmBlock: self-calibration, calibration.h)
// p_BM is a fifth parameter, ∂r_p/∂p_BM = R_WB(t) / σ_p.
class MocapFactor : public ceres::CostFunction {
 public:
  MocapFactor(const ImuPreintegration& to_sample, const Eigen::Quaterniond& q_WM,
              const Eigen::Vector3d& p_WM, const Eigen::Vector3d& p_BM, double sigma_m,
              double sigma_rad)
      : MocapFactor(to_sample, q_WM, p_WM, p_BM, sigma_m, sigma_rad, false) {}

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const PropagatedPose pose(delta_, x[0], x[1], x[2], x[3]);
    const Eigen::Vector3d p_BM =
        lever_block_ ? Eigen::Vector3d(x[4][0], x[4][1], x[4][2]) : p_BM_;
    const Eigen::Vector3d r_R =
        common::so3::LogMatrix<double>(R_WM_.transpose() * pose.R_t);
    const Eigen::Vector3d a = pose.R_i_dp + pose.R_t * p_BM;
    const Eigen::Vector3d r_p = pose.p_t + pose.R_t * p_BM - p_WM_;
    Eigen::Map<Eigen::Matrix<double, 6, 1>> r(residual);
    r << inv_sigma_rad_ * r_R, inv_sigma_m_ * r_p;
    if (!r.allFinite()) return false;
    if (jacobians == nullptr) return true;
    const Eigen::Matrix3d Jr_inv = common::so3::InverseRightJacobian<double>(r_R);
    if (jacobians[0]) {
      // Tangent δ of q_i: R_t → Exp(2δ) R_t.
      Eigen::Matrix<double, 6, 3> J;
      J.topRows<3>() = inv_sigma_rad_ * 2.0 * Jr_inv * pose.R_t.transpose();
      J.bottomRows<3>() = inv_sigma_m_ * -2.0 * common::so3::Skew<double>(a);
      Eigen::Map<Eigen::Matrix<double, 6, 4, Eigen::RowMajor>> J_q(jacobians[0]);
      J_q = J * pose.P.transpose();
    }
    if (jacobians[1]) {
      Eigen::Map<Eigen::Matrix<double, 6, 3, Eigen::RowMajor>> J(jacobians[1]);
      J.setZero();
      J.bottomRows<3>() = inv_sigma_m_ * Eigen::Matrix3d::Identity();
    }
    if (jacobians[2]) {
      Eigen::Map<Eigen::Matrix<double, 6, 3, Eigen::RowMajor>> J(jacobians[2]);
      J.setZero();
      J.bottomRows<3>() = inv_sigma_m_ * delta_.dt_s * Eigen::Matrix3d::Identity();
    }
    if (jacobians[3]) {
      // b_g: R_t → R_t Exp(M ε), M = J_r(∂ΔR/∂b_g δb_g) ∂ΔR/∂b_g.
      Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> J(jacobians[3]);
      J.setZero();
      J.block<3, 3>(0, 0) = inv_sigma_rad_ * Jr_inv * pose.M;
      J.block<3, 3>(3, 0) =
          inv_sigma_m_ * (pose.R_i * delta_.dp_dbg -
                          pose.R_t * common::so3::Skew<double>(p_BM) * pose.M);
      J.block<3, 3>(3, 3) = inv_sigma_m_ * pose.R_i * delta_.dp_dba;
    }
    if (lever_block_ && jacobians[4]) {
      Eigen::Map<Eigen::Matrix<double, 6, 3, Eigen::RowMajor>> J(jacobians[4]);
      J.setZero();
      J.bottomRows<3>() = inv_sigma_m_ * pose.R_t;
    }
    return true;
  }

  static ceres::CostFunction* Create(const ImuPreintegration& to_sample,
                                     const Eigen::Quaterniond& q_WM,
                                     const Eigen::Vector3d& p_WM,
                                     const Eigen::Vector3d& p_BM, double sigma_m,
                                     double sigma_rad) {
    return new MocapFactor(to_sample, q_WM, p_WM, p_BM, sigma_m, sigma_rad);
  }
  /// The lever arm p_BM a parameter block (3, in B) after b_i.
  static ceres::CostFunction* WithLeverArmBlock(const ImuPreintegration& to_sample,
                                                const Eigen::Quaterniond& q_WM,
                                                const Eigen::Vector3d& p_WM,
                                                double sigma_m, double sigma_rad) {
    return new MocapFactor(to_sample, q_WM, p_WM, Eigen::Vector3d::Zero(), sigma_m,
                           sigma_rad, true);
  }

 private:
  MocapFactor(const ImuPreintegration& to_sample, const Eigen::Quaterniond& q_WM,
              const Eigen::Vector3d& p_WM, const Eigen::Vector3d& p_BM, double sigma_m,
              double sigma_rad, bool lever_block)
      : delta_(to_sample),
        R_WM_(q_WM.normalized().toRotationMatrix()),
        p_WM_(p_WM),
        p_BM_(p_BM),
        inv_sigma_m_(1.0 / sigma_m),
        inv_sigma_rad_(1.0 / sigma_rad),
        lever_block_(lever_block) {
    FEELER_ESTIMATION_CHECK(sigma_m > 0 && sigma_rad > 0, "mocap noise must be > 0");
    set_num_residuals(6);
    *mutable_parameter_block_sizes() = {4, 3, 3, 6};
    if (lever_block) mutable_parameter_block_sizes()->push_back(3);
  }

  PreintegratedDelta delta_;
  Eigen::Matrix3d R_WM_;
  Eigen::Vector3d p_WM_, p_BM_;
  double inv_sigma_m_, inv_sigma_rad_;
  bool lever_block_;
};

// Pressure depth of B's origin at its sampling instant, Δt after keyframe i
// (propagated as for MocapFactor): r = ( −z_WB(t) − d̃ ) / σ_d. 1 residual;
// parameters q_i, p_i, v_i, b_i; analytic Jacobians.
class DepthFactor : public ceres::SizedCostFunction<1, 4, 3, 3, 6> {
 public:
  DepthFactor(const ImuPreintegration& to_sample, double depth_m, double sigma_m)
      : delta_(to_sample), depth_m_(depth_m), inv_sigma_m_(1.0 / sigma_m) {
    FEELER_ESTIMATION_CHECK(sigma_m > 0, "depth noise must be > 0");
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const PropagatedPose pose(delta_, x[0], x[1], x[2], x[3]);
    residual[0] = inv_sigma_m_ * (-pose.p_t.z() - depth_m_);
    if (!std::isfinite(residual[0])) return false;
    if (jacobians == nullptr) return true;
    const Eigen::RowVector3d minus_ez(0.0, 0.0, -inv_sigma_m_);
    if (jacobians[0]) {
      const Eigen::RowVector3d J =
          minus_ez * (-2.0 * common::so3::Skew<double>(pose.R_i_dp));
      Eigen::Map<Eigen::Matrix<double, 1, 4>> J_q(jacobians[0]);
      J_q = J * pose.P.transpose();
    }
    if (jacobians[1]) {
      Eigen::Map<Eigen::RowVector3d> J_p(jacobians[1]);
      J_p = minus_ez;
    }
    if (jacobians[2]) {
      Eigen::Map<Eigen::RowVector3d> J_v(jacobians[2]);
      J_v = minus_ez * delta_.dt_s;
    }
    if (jacobians[3]) {
      Eigen::Map<Eigen::Matrix<double, 1, 6>> J(jacobians[3]);
      J.head<3>() = minus_ez * pose.R_i * delta_.dp_dbg;
      J.tail<3>() = minus_ez * pose.R_i * delta_.dp_dba;
    }
    return true;
  }

  static ceres::CostFunction* Create(const ImuPreintegration& to_sample, double depth_m,
                                     double sigma_m) {
    return new DepthFactor(to_sample, depth_m, sigma_m);
  }

 private:
  PreintegratedDelta delta_;
  double depth_m_, inv_sigma_m_;
};

// Weak prior on a keyframe's velocity and biases about given values:
//   r = ( (v − v̄) / σ_v, (b_g − b̄_g) / σ_g, (b_a − b̄_a) / σ_a ),
// each σ > 0 (a term is left out by not adding the factor). 9 residuals;
// parameters v_i, b_i.
class VelocityBiasPrior {
 public:
  VelocityBiasPrior(const Eigen::Vector3d& v, const Eigen::Matrix<double, 6, 1>& b,
                    double sigma_v, double sigma_g, double sigma_a)
      : v_(v), b_(b) {
    FEELER_ESTIMATION_CHECK(sigma_v > 0 && sigma_g > 0 && sigma_a > 0,
                            "velocity and bias prior std must be > 0");
    inv_sigma_v_ = 1.0 / sigma_v;
    inv_sigma_g_ = 1.0 / sigma_g;
    inv_sigma_a_ = 1.0 / sigma_a;
  }

  template <typename T>
  bool operator()(const T* v, const T* b, T* residual) const {
    for (int k = 0; k < 3; ++k) {
      residual[k] = T(inv_sigma_v_) * (v[k] - T(v_[k]));
      residual[3 + k] = T(inv_sigma_g_) * (b[k] - T(b_[k]));
      residual[6 + k] = T(inv_sigma_a_) * (b[3 + k] - T(b_[3 + k]));
    }
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& v,
                                     const Eigen::Matrix<double, 6, 1>& b, double sigma_v,
                                     double sigma_g, double sigma_a) {
    return new ceres::AutoDiffCostFunction<VelocityBiasPrior, 9, 3, 6>(
        new VelocityBiasPrior(v, b, sigma_v, sigma_g, sigma_a));
  }

 private:
  Eigen::Vector3d v_;
  Eigen::Matrix<double, 6, 1> b_;
  double inv_sigma_v_ = 0.0, inv_sigma_g_ = 0.0, inv_sigma_a_ = 0.0;
};

// Contact of the tip sphere with a wall patch, at the haptic frame's true
// sampling instant t, Δt = t − t_i after keyframe i (the pose propagated as
// for MocapFactor): the tip-sphere centre lies at the sphere's radius r
// outside the patch's plane n·x = d,
//
//   p_WT = p_WB(t) + R_WB(t) (p_BA + Rz(θ) p_AT(ψ))   (model::MeasurementModel)
//   r_c  = ( nᵀ p_WT − d − r ) / σ_c
//
// with θ the motor angle, ψ = Γ/c, and σ_c the contact noise along the normal
// (the caller's: θ, ψ and time-offset noise through the model's Jacobian, and
// the unmodelled error). Automatic differentiation through the templated
// measurement model. 1 residual; parameters q_i, p_i, v_i, b_i, n (unit,
// ceres::SphereManifold<3>), d.
class ContactFactor {
 public:
  ContactFactor(const ImuPreintegration& to_sample, const model::MeasurementModel* model,
                const Eigen::Vector3d& p_BA, double theta, double psi, double radius_m,
                double sigma_m)
      : delta_(to_sample),
        model_(model),
        p_BA_(p_BA),
        theta_(theta),
        psi_(psi),
        radius_m_(radius_m),
        inv_sigma_m_(1.0 / sigma_m) {
    FEELER_ESTIMATION_CHECK(model != nullptr && sigma_m > 0,
                            "contact factor needs a model and noise > 0");
  }

  template <typename T>
  bool operator()(const T* q_i, const T* p_i, const T* v_i, const T* b_i, const T* n,
                  const T* d, T* residual) const {
    Eigen::Quaternion<T> q_t;
    Vec3<T> p_t;
    delta_.PredictPose(q_i, p_i, v_i, b_i, &q_t, &p_t);
    const Vec3<T> p_WT = model_->TipPositionInW<T>(q_t.toRotationMatrix(), p_t,
                                                   p_BA_.cast<T>(), T(theta_), T(psi_));
    const Eigen::Map<const Vec3<T>> n_W(n);
    residual[0] = T(inv_sigma_m_) * (n_W.dot(p_WT) - d[0] - T(radius_m_));
    return true;
  }

  static ceres::CostFunction* Create(const ImuPreintegration& to_sample,
                                     const model::MeasurementModel* model,
                                     const Eigen::Vector3d& p_BA, double theta,
                                     double psi, double radius_m, double sigma_m) {
    return new ceres::AutoDiffCostFunction<ContactFactor, 1, 4, 3, 3, 6, 3, 1>(
        new ContactFactor(to_sample, model, p_BA, theta, psi, radius_m, sigma_m));
  }

 private:
  PreintegratedDelta delta_;
  const model::MeasurementModel* model_;
  Eigen::Vector3d p_BA_;
  double theta_, psi_, radius_m_, inv_sigma_m_;
};

// The exact Huber reweighting of one part of a stacked keyframe block
// (KeyframeMeasurementsFactor, LeverArmKeyframeFactor): with s = ‖r‖² above
// the scale b², ρ(s) = 2 b √s − b², r' = w r and J' = w J + 2 w'(s) r rᵀ J,
//
//   w = √(ρ/s),  dw/ds = (ρ'(s) s − ρ) / (2 w s²),  ρ' = b/√s.
//
// HuberPartWeight gives w and 2 dw/ds, false (nothing to change) when s ≤ b²
// or b ≤ 0; HuberPartJacobian applies J' to the columns of `J` (m rows, any
// column split: each column's update is its own), the caller r' = w r.
struct HuberPartWeights {
  double w = 1.0;
  double two_dw_ds = 0.0;
};
inline bool HuberPartWeight(double squared_norm, double scale, HuberPartWeights* out) {
  const double s = squared_norm, b2 = scale * scale;
  if (scale <= 0 || s <= b2) return false;
  const double sqrt_s = std::sqrt(s);
  const double rho = 2.0 * scale * sqrt_s - b2;
  out->w = std::sqrt(rho / s);
  out->two_dw_ds = 2.0 * ((scale * sqrt_s - rho) / (2.0 * out->w * s * s));
  return true;
}
template <typename Residual, typename Jacobian>
void HuberPartJacobian(const HuberPartWeights& h, const Eigen::MatrixBase<Residual>& r,
                       Eigen::MatrixBase<Jacobian>& J) {
  const Eigen::Matrix<double, 1, Jacobian::ColsAtCompileTime> g =
      r.transpose() * J;  // ½ ds/dx
  J = (h.w * J + h.two_dw_ds * r * g).eval();
}

// The measurements of one keyframe stacked into one residual block: parts
// (MocapFactor, DepthFactor, ...) on the keyframe's q_i, p_i, v_i, b_i, each
// with its own Huber scale (0: none), so that Ceres handles one block per
// keyframe instead of one per sample (its per-block costs of building,
// evaluating and forming JᵀJ dominated the batch solve with 7000
// motion-capture blocks on the 70 s pool_wall). The cost is that of the
// parts with their losses applied one by one, as when each is its own block:
// a part with ‖r‖² = s above the scale b² is scaled to
//
//   r' = w(s) r,  w = √(ρ(s)/s),  ρ(s) = 2 b √s − b²  (Huber),
//
// so that ‖r'‖² = ρ(s), with the exact Jacobian J' = w J + 2 w'(s) r rᵀ J
// (Ceres' corrector for the same ρ takes another Gauss–Newton approximation
// of the same cost; below the scale both are r and J). Parts own nothing of
// the problem; the factor owns its parts. Residuals: the parts' in order.
class KeyframeMeasurementsFactor : public ceres::CostFunction {
 public:
  KeyframeMeasurementsFactor() { *mutable_parameter_block_sizes() = {4, 3, 3, 6}; }

  /// Appends a part (parameter blocks 4, 3, 3, 6; not null), robust above
  /// `huber_scale` (0: not robust).
  void Add(ceres::CostFunction* part, double huber_scale) {
    FEELER_ESTIMATION_CHECK(
        part != nullptr && part->parameter_block_sizes() == parameter_block_sizes(),
        "a keyframe part takes the blocks q, p, v, b");
    FEELER_ESTIMATION_CHECK(huber_scale >= 0, "Huber scale must be >= 0");
    parts_.emplace_back(part);
    scales_.push_back(huber_scale);
    offsets_.push_back(num_residuals());
    set_num_residuals(num_residuals() + part->num_residuals());
  }
  bool empty() const { return parts_.empty(); }
  size_t size() const { return parts_.size(); }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    static constexpr int kSizes[4] = {4, 3, 3, 6};
    for (size_t i = 0; i < parts_.size(); ++i) {
      const int row = offsets_[i], m = parts_[i]->num_residuals();
      double* J[4] = {nullptr, nullptr, nullptr, nullptr};
      if (jacobians != nullptr)
        for (int b = 0; b < 4; ++b)
          if (jacobians[b]) J[b] = jacobians[b] + row * kSizes[b];
      if (!parts_[i]->Evaluate(x, residual + row, jacobians ? J : nullptr)) return false;
      Eigen::Map<Eigen::VectorXd> r(residual + row, m);
      HuberPartWeights h;
      if (!HuberPartWeight(r.squaredNorm(), scales_[i], &h)) continue;
      if (jacobians != nullptr) {
        for (int b = 0; b < 4; ++b) {
          if (!J[b]) continue;
          Eigen::Map<
              Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
              Jb(J[b], m, kSizes[b]);
          HuberPartJacobian(h, r, Jb);
        }
      }
      r *= h.w;
    }
    return true;
  }

 private:
  std::vector<std::unique_ptr<ceres::CostFunction>> parts_;
  std::vector<double> scales_;
  std::vector<int> offsets_;
};

// A keyframe's stacked measurements (KeyframeMeasurementsFactor) handed to
// the solver as their Gauss–Newton square root: with J (m × 15, over the
// tangent of q, p, v, b) and r (m) of the stack at x,
//
//   r' = ( y, √(‖r‖² − ‖y‖²) ),  J' = ( R ; 0 ),  RᵀR = JᵀJ,  Rᵀy = Jᵀr
//
// (R and y from the Cholesky factor of JᵀJ, or from the Householder QR of J when a
// column is all but dependent on those before it). Then ‖r'‖ = ‖r‖, J'ᵀJ' = JᵀJ, J'ᵀr' =
// Jᵀr and ‖J'δ + r'‖ = ‖Jδ + r‖ for every step δ: the cost, gradient, Gauss–Newton
// matrix, Jacobi scaling, Levenberg–Marquardt model and covariances are the stack's, with
// 16 residuals in place of m (62 at 0.1 s keyframes with 100 Hz motion capture and 20 Hz
// depth: the solver's Jacobian shrinks ~2.4× on pool_wall). J' is not the derivative of
// r' (the last row's is dropped: it does not enter any of these), so it is not for
// numeric Jacobian checks. Without Jacobians, r' = (‖r‖, 0, …): the same cost. Owns the
// stack.
class CompressedKeyframeFactor : public ceres::CostFunction {
 public:
  static constexpr int kTangent = 15;
  explicit CompressedKeyframeFactor(std::unique_ptr<KeyframeMeasurementsFactor> stack)
      : stack_(std::move(stack)) {
    FEELER_ESTIMATION_CHECK(stack_ != nullptr && !stack_->empty(),
                            "a compressed keyframe factor needs measurements");
    *mutable_parameter_block_sizes() = {4, 3, 3, 6};
    set_num_residuals(kTangent + 1);
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    using RowMajor =
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const int m = stack_->num_residuals();
    // The stack's residuals and Jacobians in one buffer kept per thread,
    // grown to the largest stack (six heap blocks per evaluation before);
    // each array starts on a 64-byte boundary, as a heap matrix's would.
    const Eigen::Index step = (m + 7) / 8 * 8;
    thread_local std::vector<double, Eigen::aligned_allocator<double>> scratch;
    if (scratch.size() < static_cast<size_t>(32 * step) + 8)
      scratch.resize(static_cast<size_t>(32 * step) + 8);
    double* const base = reinterpret_cast<double*>(
        (reinterpret_cast<std::uintptr_t>(scratch.data()) + 63) & ~std::uintptr_t{63});
    Eigen::Map<Eigen::VectorXd> r(base, m);
    Eigen::Map<Eigen::Matrix<double, kTangent + 1, 1>> out(residual);
    if (jacobians == nullptr) {
      if (!stack_->Evaluate(x, r.data(), nullptr)) return false;
      out.setZero();
      out[0] = r.norm();
      return std::isfinite(out[0]);
    }
    using Map = Eigen::Map<RowMajor>;
    Map J_q(base + step, m, 4), J_p(base + 5 * step, m, 3), J_v(base + 8 * step, m, 3),
        J_b(base + 11 * step, m, 6);
    double* J[4] = {J_q.data(), J_p.data(), J_v.data(), J_b.data()};
    if (!stack_->Evaluate(x, r.data(), J)) return false;
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
    manifold_.PlusJacobian(x[0], P.data());
    Eigen::Map<TangentJacobian> Jt(base + 17 * step, m, kTangent);
    Jt.leftCols<3>().noalias() = J_q.lazyProduct(P);  // not the general product's packing
    Jt.middleCols<3>(3) = J_p;
    Jt.middleCols<3>(6) = J_v;
    Jt.rightCols<6>() = J_b;
    Eigen::Matrix<double, kTangent, kTangent> R;
    out.setZero();
    if (!SquareRootByCholesky(Jt, r, &R, &out)) SquareRootByQr(Jt, r, &R, &out);
    if (!out.allFinite() || !R.allFinite()) return false;
    // Ambient Jacobians: the solver takes J_q P (P has orthonormal columns).
    if (jacobians[0]) {
      Map Jq(jacobians[0], kTangent + 1, 4);
      Jq.topRows<kTangent>().noalias() = R.leftCols<3>() * P.transpose();
      Jq.bottomRows<1>().setZero();
    }
    static constexpr int kOffset[4] = {0, 3, 6, 9}, kSize[4] = {3, 3, 3, 6};
    for (int b = 1; b < 4; ++b) {
      if (!jacobians[b]) continue;
      Map Jb(jacobians[b], kTangent + 1, kSize[b]);
      Jb.topRows<kTangent>() = R.middleCols(kOffset[b], kSize[b]);
      Jb.bottomRows<1>().setZero();
    }
    return true;
  }

  // The two ways to the square root (public for the tests' checks).
  using TangentJacobian = Eigen::Matrix<double, Eigen::Dynamic, kTangent>;
  using Matrix15 = Eigen::Matrix<double, kTangent, kTangent>;

  // From the normal equations, H = JᵀJ = LLᵀ: R = Lᵀ, y = L⁻¹ Jᵀ r, and the
  // last entry √(‖r‖² − ‖y‖²) (‖y‖² = rᵀ J H⁻¹ Jᵀ r ≤ ‖r‖², its projection on
  // the columns of J). RᵀR = H and Rᵀy = Jᵀr to rounding, as the solver's
  // own normal equations are formed (it squares J' into J'ᵀJ' = H), with
  // 120 dot products of the stack's columns in place of 15 Householder
  // reflections of the m × 15 stack. The cancellation in the last entry
  // costs nothing: ‖r'‖² = ‖y‖² + (‖r‖² − ‖y‖²) = ‖r‖² to rounding. False (leaving *R,
  // *out to the QR) when a pivot L_ii² is below 1e-8 of H_ii: column i all but in the
  // span of the columns before it (a stack of fewer than 15 rows, or motion-capture
  // samples that do not reach v and b), where rounding in H would show in y.
  static bool SquareRootByCholesky(
      const Eigen::Ref<const TangentJacobian>& Jt,
      const Eigen::Ref<const Eigen::VectorXd>& r, Matrix15* R,
      Eigen::Map<Eigen::Matrix<double, kTangent + 1, 1>>* out) {
    if (Jt.rows() < kTangent) return false;
    constexpr double kMinPivot = 1e-8;
    // The lower triangle of H by the columns' dot products (contiguous in
    // the column-major stack): Eigen's rank update goes through its general
    // matrix product, whose packing costs more than the product at m ≈ 60.
    Matrix15 H;
    for (int j = 0; j < kTangent; ++j)
      for (int i = j; i < kTangent; ++i) H(i, j) = Jt.col(i).dot(Jt.col(j));
    const Eigen::Matrix<double, kTangent, 1> diag = H.diagonal();
    Eigen::LLT<Eigen::Ref<Matrix15>, Eigen::Lower> llt(H);  // in place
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

  // Householder QR, Jt = Q (R; 0): y = (Qᵀ r)_{0..14}, and the rest of Qᵀ r
  // gives ‖r‖² − ‖y‖² without cancellation; any rank and any m. Overwrites
  // Jt and r.
  static void SquareRootByQr(TangentJacobian* Jt, Eigen::VectorXd* r, Matrix15* R,
                             Eigen::Map<Eigen::Matrix<double, kTangent + 1, 1>>* out) {
    SquareRootByQr(Eigen::Ref<TangentJacobian>(*Jt), Eigen::Ref<Eigen::VectorXd>(*r), R,
                   out);
  }
  static void SquareRootByQr(Eigen::Ref<TangentJacobian> Jt,
                             Eigen::Ref<Eigen::VectorXd> r, Matrix15* R,
                             Eigen::Map<Eigen::Matrix<double, kTangent + 1, 1>>* out) {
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
  std::unique_ptr<KeyframeMeasurementsFactor> stack_;
  ceres::EigenQuaternionManifold manifold_;
};

// The contact factor without calibration states, analytic: θ and ψ are
// measurements, so the tip-sphere centre in B,
//   p_BT = p_BA + Rz(θ) p_AT(ψ)   (model::MeasurementModel, once),
// is a constant and the residual of ContactFactor is a point-to-plane one,
//   r_c = ( nᵀ (p_WB(t) + R_WB(t) p_BT − o) − d − r ) / σ_c,
// with the pose propagated as for MocapFactor and d the plane's offset at
// the patch's centre o (`patch_centre_W`; zero: at W's origin, as
// ContactFactor): a patch touched along one line turns about it, and with
// the offset at W's origin that turn is a curved valley d = n(φ)ᵀ o of
// (n, d) that the Gauss–Newton steps cut across; about o it is a turn of n
// at d fixed (as CalibratedContactResidual). With a = R_i Δp(b) + R_t p_BT
// and the rotations perturbed in W (Ceres' quaternion tangent δ = φ/2):
//   ∂r/∂δ_i = −2 nᵀ [a]× / σ,  ∂r/∂p_i = nᵀ / σ,  ∂r/∂v_i = Δt nᵀ / σ,
//   ∂r/∂b_g = nᵀ (R_i ∂Δp/∂b_g − R_t [p_BT]× M) / σ,
//   ∂r/∂b_a = nᵀ R_i ∂Δp/∂b_a / σ,  ∂r/∂n = (p_WT − o)ᵀ / σ,  ∂r/∂d = −1 / σ
// (M as in PropagatedPose). Equal to ContactFactor at o = 0 (factors_test.cc),
// ~10× cheaper to evaluate. 1 residual; parameters q_i, p_i, v_i, b_i, n, d.
class PlaneContactFactor : public ceres::SizedCostFunction<1, 4, 3, 3, 6, 3, 1> {
 public:
  PlaneContactFactor(const ImuPreintegration& to_sample,
                     const model::MeasurementModel& model, const Eigen::Vector3d& p_BA,
                     double theta, double psi, double radius_m, double sigma_m,
                     const Eigen::Vector3d& patch_centre_W = Eigen::Vector3d::Zero())
      : delta_(to_sample),
        p_BT_(model.TipPositionInW<double>(Eigen::Matrix3d::Identity(),
                                           Eigen::Vector3d::Zero(), p_BA, theta, psi)),
        centre_(patch_centre_W),
        radius_m_(radius_m),
        inv_sigma_m_(1.0 / sigma_m) {
    FEELER_ESTIMATION_CHECK(sigma_m > 0, "contact noise must be > 0");
  }

  bool Evaluate(double const* const* x, double* residual,
                double** jacobians) const override {
    const PropagatedPose pose(delta_, x[0], x[1], x[2], x[3]);
    const Eigen::Map<const Eigen::Vector3d> n(x[4]);
    const Eigen::Vector3d R_t_p_BT = pose.R_t * p_BT_;
    const Eigen::Vector3d p_CT = pose.p_t + R_t_p_BT - centre_;  // from the centre
    residual[0] = inv_sigma_m_ * (n.dot(p_CT) - x[5][0] - radius_m_);
    if (!std::isfinite(residual[0])) return false;
    if (jacobians == nullptr) return true;
    const Eigen::RowVector3d n_s = inv_sigma_m_ * n.transpose();
    if (jacobians[0]) {
      const Eigen::RowVector3d J =
          n_s * (-2.0 * common::so3::Skew<double>(pose.R_i_dp + R_t_p_BT));
      Eigen::Map<Eigen::Matrix<double, 1, 4>> J_q(jacobians[0]);
      J_q = J * pose.P.transpose();
    }
    using MapRow3 = Eigen::Map<Eigen::RowVector3d>;
    if (jacobians[1]) MapRow3{jacobians[1]} = n_s;
    if (jacobians[2]) MapRow3{jacobians[2]} = n_s * delta_.dt_s;
    if (jacobians[3]) {
      Eigen::Map<Eigen::Matrix<double, 1, 6>> J(jacobians[3]);
      J.head<3>() = n_s * (pose.R_i * delta_.dp_dbg -
                           pose.R_t * common::so3::Skew<double>(p_BT_) * pose.M);
      J.tail<3>() = n_s * pose.R_i * delta_.dp_dba;
    }
    if (jacobians[4]) MapRow3{jacobians[4]} = inv_sigma_m_ * p_CT.transpose();
    if (jacobians[5]) jacobians[5][0] = -inv_sigma_m_;
    return true;
  }

  static ceres::CostFunction* Create(
      const ImuPreintegration& to_sample, const model::MeasurementModel& model,
      const Eigen::Vector3d& p_BA, double theta, double psi, double radius_m,
      double sigma_m, const Eigen::Vector3d& patch_centre_W = Eigen::Vector3d::Zero()) {
    return new PlaneContactFactor(to_sample, model, p_BA, theta, psi, radius_m, sigma_m,
                                  patch_centre_W);
  }

 private:
  PreintegratedDelta delta_;
  Eigen::Vector3d p_BT_, centre_;
  double radius_m_, inv_sigma_m_;
};

// The contact factor's σ_c (m) along the patch normal n: θ and ψ through the
// model at attitude q_WB, the time offset through the body's velocity v_WB,
// and the unmodelled error:
//   σ_c² = (nᵀ ∂p_WT/∂θ)² var_θ + (nᵀ ∂p_WT/∂ψ)² (var_ψ + ψ² var_c/c)
//          + (nᵀ v_WB)² var_t + var_model.
inline double ContactSigma(const model::MeasurementModel& model,
                           const Eigen::Quaterniond& q_WB, const Eigen::Vector3d& v_WB,
                           const Eigen::Vector3d& p_BA, double theta, double psi,
                           const Eigen::Vector3d& n_W, double theta_var, double psi_var,
                           double stiffness_rel_var, double time_offset_var,
                           double model_var) {
  using Jet2 = ceres::Jet<double, 2>;
  const Eigen::Matrix<Jet2, 3, 3> R = q_WB.toRotationMatrix().cast<Jet2>();
  const Eigen::Matrix<Jet2, 3, 1> p_WT =
      model.TipPositionInW<Jet2>(R, Eigen::Matrix<Jet2, 3, 1>::Zero(), p_BA.cast<Jet2>(),
                                 Jet2(theta, 0), Jet2(psi, 1));
  double dn_dtheta = 0, dn_dpsi = 0;
  for (int a = 0; a < 3; ++a) {
    dn_dtheta += n_W[a] * p_WT[a].v[0];
    dn_dpsi += n_W[a] * p_WT[a].v[1];
  }
  const double v_n = n_W.dot(v_WB);
  return std::sqrt(dn_dtheta * dn_dtheta * theta_var +
                   dn_dpsi * dn_dpsi * (psi_var + psi * psi * stiffness_rel_var) +
                   v_n * v_n * time_offset_var + model_var);
}

// Prior on a patch's normal from its contacts' force directions:
// r = (n − n̄) / σ_n, 3 residuals on the unit n (2 effective), parameter n.
class PatchNormalPrior {
 public:
  PatchNormalPrior(const Eigen::Vector3d& n_mean, double sigma_rad)
      : n_(n_mean.normalized()), inv_sigma_(1.0 / sigma_rad) {
    FEELER_ESTIMATION_CHECK(sigma_rad > 0, "normal prior std must be > 0");
  }
  template <typename T>
  bool operator()(const T* n, T* residual) const {
    for (int k = 0; k < 3; ++k) residual[k] = T(inv_sigma_) * (n[k] - T(n_[k]));
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& n_mean, double sigma_rad) {
    return new ceres::AutoDiffCostFunction<PatchNormalPrior, 3, 3>(
        new PatchNormalPrior(n_mean, sigma_rad));
  }

 private:
  Eigen::Vector3d n_;
  double inv_sigma_;
};

}  // namespace feeler::estimation::internal
