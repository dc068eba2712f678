// Jacobian checks of the smoother's residuals (src/estimation/factors.h)
// against fourth-order central differences taken through each block's
// manifold (Ceres' quaternion and sphere Plus, steps 1e-4; factor_check.cc
// says why not ceres::GradientChecker), in the tangent spaces, at given
// states. For tests and for diagnosing a new
// configuration; the residuals are defined in estimation/factors.h and
// documented there and in BatchSmoother.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "feeler/estimation/estimation_types.h"
#include "feeler/estimation/imu_preintegration.h"

namespace feeler::model {
class MeasurementModel;
}  // namespace feeler::model

namespace feeler::estimation {

struct JacobianCheck {
  bool ok = false;  ///< Every Jacobian entry within the relative precision.
  /// Largest difference between the analytic (automatic) and the numeric
  /// Jacobians, in the manifold's tangent space, per entry relative to the
  /// larger of |analytic|, |numeric| and 1 (the residuals are whitened).
  double max_relative_error = 0.0;
  Eigen::VectorXd residual;  ///< Whitened residual at the probed states.
  /// The factor's Jacobians in the tangent spaces, one per parameter block
  /// (residuals × tangent size).
  std::vector<Eigen::MatrixXd> jacobians;
  std::string error_log;  ///< The entries beyond the precision when !ok.
};

/// The IMU factor between keyframes i and j for the preintegration `pre`.
JacobianCheck CheckImuFactor(const ImuPreintegration& pre, const KeyframeState& i,
                             const KeyframeState& j, double relative_precision);

/// The bias random-walk factor over `dt_s` between i and j.
JacobianCheck CheckBiasWalkFactor(double dt_s, const ImuNoise& noise,
                                  const KeyframeState& i, const KeyframeState& j,
                                  double relative_precision);

/// The motion-capture factor on keyframe i: `to_sample` preintegrates from the
/// keyframe to the sample's true instant, p_BM the lever arm.
JacobianCheck CheckMocapFactor(const ImuPreintegration& to_sample,
                               const MocapSample& sample, const Eigen::Vector3d& p_BM,
                               double sigma_m, double sigma_rad, const KeyframeState& i,
                               double relative_precision);

/// The motion-capture factor with the lever arm p_BM a parameter block
/// (MocapFactor::WithLeverArmBlock, self-calibration), probed at p_BM.
JacobianCheck CheckMocapFactorLeverArmBlock(const ImuPreintegration& to_sample,
                                            const MocapSample& sample,
                                            const Eigen::Vector3d& p_BM, double sigma_m,
                                            double sigma_rad, const KeyframeState& i,
                                            double relative_precision);

/// The depth factor on keyframe i.
JacobianCheck CheckDepthFactor(const ImuPreintegration& to_sample,
                               const DepthSample& sample, double sigma_m,
                               const KeyframeState& i, double relative_precision);

/// The contact factor on keyframe i and the patch (n_W unit, d_m): the tip at
/// (θ, ψ) of `model` (not null), motor axis p_BA, sphere radius r, noise
/// σ (m), its Jacobians by automatic differentiation through the model.
JacobianCheck CheckContactFactor(const ImuPreintegration& to_sample,
                                 const model::MeasurementModel* model,
                                 const Eigen::Vector3d& p_BA, double theta, double psi,
                                 double radius_m, double sigma_m, const KeyframeState& i,
                                 const Eigen::Vector3d& n_W, double d_m,
                                 double relative_precision);

/// The analytic point-to-plane contact factor that the smoother uses when no
/// calibration state is estimated (θ and ψ fixed: the tip centre is a
/// constant point of B), with the arguments of CheckContactFactor.
/// `patch_centre_W`: the point at which d is the plane's offset.
JacobianCheck CheckPlaneContactFactor(
    const ImuPreintegration& to_sample, const model::MeasurementModel* model,
    const Eigen::Vector3d& p_BA, double theta, double psi, double radius_m,
    double sigma_m, const KeyframeState& i, const Eigen::Vector3d& n_W, double d_m,
    double relative_precision,
    const Eigen::Vector3d& patch_centre_W = Eigen::Vector3d::Zero());

/// The mocap-free contact factor on a wall n_W·x = d_m held fixed
/// (FixedPlaneContactFactor: the distance over its σ at the state, σ² =
/// (n·R_t ∂p_BT/∂θ)² theta_var + (n·R_t ∂p_BT/∂ψ)² psi_var + rest_var), on
/// keyframe i's blocks (q, p, v, b).
JacobianCheck CheckFixedPlaneContactFactor(
    const ImuPreintegration& to_sample, const model::MeasurementModel* model,
    const Eigen::Vector3d& p_BA, double theta, double psi, double radius_m,
    const Eigen::Vector3d& n_W, double d_m, double theta_var, double psi_var,
    double rest_var, const KeyframeState& i, double relative_precision);

/// Motion-capture samples of keyframe i stacked into one residual block, each
/// sample's 6 residuals robust above `huber_scale` (0: not): to_sample[s]
/// preintegrates from the keyframe to samples[s]' true instant (equal sizes).
JacobianCheck CheckStackedMocapFactor(const std::vector<ImuPreintegration>& to_sample,
                                      const std::vector<MocapSample>& samples,
                                      const Eigen::Vector3d& p_BM, double sigma_m,
                                      double sigma_rad, double huber_scale,
                                      const KeyframeState& i, double relative_precision);

/// A keyframe's stacked motion-capture samples (as CheckStackedMocapFactor)
/// against their Gauss–Newton square root (CompressedKeyframeFactor), at
/// keyframe i, in the tangent space (q as Ceres' quaternion tangent δ, then
/// p, v, b): the normal equations, gradient and cost of both, and which
/// factorisation the square root took.
struct CompressionCheck {
  Eigen::MatrixXd JtJ_stack, JtJ_compressed;  ///< 15 × 15.
  Eigen::VectorXd Jtr_stack, Jtr_compressed;  ///< 15.
  double cost_stack = 0.0;       ///< ½‖r‖² of the stack (its losses applied).
  double cost_compressed = 0.0;  ///< ½‖r'‖² with Jacobians requested.
  double cost_compressed_residual_only = 0.0;  ///< ½‖r'‖² without.
  int rows = 0;                                ///< Of the stack.
  bool by_cholesky = false;  ///< From JᵀJ's Cholesky factor (else the QR).
  /// The square root from the QR alone (RᵀR and Rᵀy), for comparison.
  Eigen::MatrixXd JtJ_qr;
  Eigen::VectorXd Jtr_qr;
};
CompressionCheck CheckCompressedMocapStack(
    const std::vector<ImuPreintegration>& to_sample,
    const std::vector<MocapSample>& samples, const Eigen::Vector3d& p_BM, double sigma_m,
    double sigma_rad, double huber_scale, const KeyframeState& i);

/// The marginalization prior r = S (x ⊟ x0) + r0 (window_estimator.h) on one
/// keyframe's blocks (q, p, v, b), made from the Gauss–Newton system
/// (H, b) over their 15 tangent coordinates (Ceres' quaternion δ = φ/2, p, v,
/// b_g, b_a) at `x0` with nothing dropped, probed at `x` (away from x0, so
/// that the J_l⁻¹ of the quaternion difference is exercised). `ok` false too
/// when H has no positive eigenvalue.
JacobianCheck CheckMarginalizationPrior(const KeyframeState& x0,
                                        const Eigen::Matrix<double, 15, 15>& H,
                                        const Eigen::Matrix<double, 15, 1>& b,
                                        const KeyframeState& x,
                                        double relative_precision);

/// The marginalization prior on a wall patch's blocks (n on the unit sphere,
/// ceres::SphereManifold<3>; d), made from the Gauss–Newton system (H, b) over
/// their 3 tangent coordinates (the sphere manifold's 2, d) at (n0, d0) with
/// nothing dropped, probed at (n, d) (away from n0, so that the Minus
/// Jacobian off the linearisation point is exercised).
JacobianCheck CheckPatchMarginalizationPrior(const Eigen::Vector3d& n0, double d0,
                                             const Eigen::Matrix3d& H,
                                             const Eigen::Vector3d& b,
                                             const Eigen::Vector3d& n, double d,
                                             double relative_precision);

/// The self-calibrating contact factor (src/estimation/calibration_factors.h)
/// on keyframe i and the patch (n_W unit, d_m) with the contact block
/// `calibration` (δθ rad, s, τ s) and the Mz zero's knots b_a, b_b (N·m):
/// the frame's (θ, ψ) of `model` (not null), the gyro ω̃ at the frame,
/// stiffness c (N·m/rad), the later knot's weight w. `automatic`: the functor
/// under automatic differentiation (the reference), else the analytic factor
/// the smoother solves with. `patch_centre_W`: the point at which d is the
/// plane's offset.
JacobianCheck CheckCalibratedContactFactor(
    const ImuPreintegration& to_sample, const model::MeasurementModel* model,
    const Eigen::Vector3d& p_BA, const Eigen::Vector3d& gyro_B, double theta, double psi,
    double stiffness_N_m_rad, double knot_weight, double radius_m, double sigma_m,
    const KeyframeState& i, const Eigen::Vector3d& n_W, double d_m,
    const Eigen::Vector3d& calibration, double b_a, double b_b, bool automatic,
    double relative_precision,
    const Eigen::Vector3d& patch_centre_W = Eigen::Vector3d::Zero());

/// Gauss–Newton quantities of a set of residuals over the tangents of a
/// keyframe's q, p, v, b and the lever arm p_BM (18): H = JᵀJ, g = Jᵀr and
/// the cost Σρ(‖r‖²) (ρ the Huber loss, or ‖r‖²), robust parts weighted as
/// the solver does (g is ½ the cost's gradient).
struct NormalEquations {
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  double cost = 0.0;
  /// LeverArmKeyframeStackNormalEquations' `stack`: whether the block's
  /// weighted stack (the Huber weights applied, the attitude rows apart)
  /// takes the square root from its normal equations
  /// (LeverArmKeyframeFactor::SquareRootByCholesky) rather than the QR.
  bool by_cholesky = false;
  /// LeverArmKeyframeStackNormalEquations' `stack`: the rows the block's
  /// square root takes as attitude rows (non-zero only in q's and the gyro
  /// bias's columns: a 6 × 6 share of H; counted whichever path is taken),
  /// and the largest differences of that square root's RᵀR and Rᵀy (its H
  /// and g) from the whole weighted stack's, both by the Cholesky, relative
  /// to the largest entry of each: 0 when the split stack takes the QR,
  /// infinite when only the whole stack's Cholesky fails.
  int attitude_rows = 0;
  double split_H_difference = 0.0;
  double split_g_difference = 0.0;
  /// The block's Evaluate with Jacobians against the weighted stack built
  /// apart from it: JᵀJ and Jᵀr (relative to the largest entry of each) and
  /// the cost (relative).
  double weighted_H_difference = 0.0;
  double weighted_g_difference = 0.0;
  double weighted_cost_difference = 0.0;
};

/// Motion-capture samples with the lever arm a parameter block and depth
/// samples of keyframe i, as the one compressed block of the lever-arm
/// calibration (LeverArmKeyframeFactor, src/estimation/calibration_factors.h)
/// into `stack`, and as their own factors into `parts` (H from the parts'
/// Jacobians, g = ρ'(s) Jᵀr, the cost Σρ: H is the solver's only for parts
/// within their Huber scale). mocap_to_sample[s] preintegrates to mocap[s]'
/// true instant, depth_to_sample[s] to depth[s]'s. False when an evaluation
/// fails.
bool LeverArmKeyframeStackNormalEquations(
    const std::vector<ImuPreintegration>& mocap_to_sample,
    const std::vector<MocapSample>& mocap,
    const std::vector<ImuPreintegration>& depth_to_sample,
    const std::vector<DepthSample>& depth, const Eigen::Vector3d& p_BM, double sigma_m,
    double sigma_rad, double depth_sigma_m, double huber_scale, const KeyframeState& i,
    NormalEquations* stack, NormalEquations* parts);

}  // namespace feeler::estimation
