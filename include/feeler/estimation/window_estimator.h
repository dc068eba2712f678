// Sliding-window estimator of the body state: the online counterpart of the
// BatchSmoother, with the same keyframes (X_WB, v_WB, IMU biases at a fixed
// interval on the IMU's sample instants) and the same factors (IMU
// preintegration, bias random walk, motion capture through the lever arm at
// stamp − latency with a Huber loss, depth), over the newest
// `window_keyframes` keyframes only.
//
// Marginalization. When the window holds more keyframes than its length, the
// oldest one and every factor touching it (its motion-capture and depth
// factors, the IMU and bias-walk factors to the next keyframe, the previous
// prior) are linearised at the current estimate; the Gauss–Newton system
// H δx = −b over (dropped, kept) tangent coordinates is reduced by the Schur
// complement to the kept states, H* = H_kk − H_kd H_dd⁻¹ H_dk and
// b* = b_k − H_kd H_dd⁻¹ b_d, and written as the Gaussian prior
//
//   r = S (x ⊟ x0) + r0,   Sᵀ S = H*,  Sᵀ r0 = b*
//
// (S = Λ^½ Vᵀ from the eigen-decomposition of H*, eigenvalues below 1e-9 of
// the largest dropped). x0 is the estimate at marginalization, frozen:
// first-estimate Jacobians. The kept states are those of the next keyframe
// (only the IMU and bias-walk factors link keyframes), so the prior always
// sits on the oldest keyframe of the window. Quaternion differences are taken
// in the tangent space of Ceres' quaternion manifold, ½ Log(q q0⁻¹)
// (common::so3::Log).
//
// Each Solve is Levenberg–Marquardt with SPARSE_NORMAL_CHOLESKY, capped at
// `max_iterations` and `max_solve_time_s`; then the marginal covariance of the
// newest keyframe from the window's Hessian.
//
// Usage (a replay or a driver loop):
//   WindowEstimator estimator(WindowEstimator::Options::FromConfig(system));
//   for each sample, in arrival order: estimator.Push(sample);
//                                      if (estimator.SolveDue()) estimator.Solve(&s);
//   estimator.LatestPose(&X_WB, &cov);
//
// Thread-safety: not thread-safe. One caller owns the estimator and calls
// Push, Solve and the accessors from one thread (or serialises them with its
// own mutex). LatestPose never waits for a solve: it is the newest keyframe
// propagated by the IMU samples pushed since, updated on every Push of an IMU
// sample. Push does not allocate once the buffers have reached their steady
// size; Solve builds its Ceres problem, which allocates.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/estimation/estimation_types.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/estimation/measurement_noise.h"

namespace feeler::estimation {

class WindowEstimator {
 public:
  /// The sensors' noise (MeasurementNoise) and the solver's settings.
  struct Options : MeasurementNoise {
    /// Keyframes kept in the window (≥ 2); the oldest beyond it are
    /// marginalized.
    int window_keyframes = 10;
    /// Time between keyframes (s), on the IMU's sample instants.
    double keyframe_interval_s = 0.1;
    /// Weak prior on the first keyframe's velocity (about 0) and biases
    /// (about 0), so that the first windows are well posed; added when all
    /// three are > 0 (set one ≤ 0 for none).
    double initial_velocity_std_m_s = 1.0;
    double initial_gyro_bias_std_rad_s = 0.05;
    double initial_accel_bias_std_m_s2 = 0.5;
    /// Caps of one Solve.
    int max_iterations = 10;
    double max_solve_time_s = 0.004;
    /// Compute the newest keyframe's marginal covariance after each Solve.
    bool compute_covariance = true;

    /// The sensors' values from the system config (sensors.imu, .mocap,
    /// .depth); the rest at their defaults.
    static Options FromConfig(const config::SystemConfig& system);
    /// False with `*error` naming the first field out of range.
    bool IsValid(std::string* error) const;
  };

  /// One Solve.
  struct Summary {
    int keyframes = 0;  ///< In the window during the solve.
    int mocap_factors = 0;
    int depth_factors = 0;
    bool has_prior = false;  ///< A marginalization prior was in the problem.
    int iterations = 0;
    double initial_cost = 0.0;
    double final_cost = 0.0;
    double solve_time_s = 0.0;       ///< Ceres.
    double covariance_time_s = 0.0;  ///< Newest keyframe's covariance.
    double marginalization_time_s = 0.0;
    double total_time_s = 0.0;  ///< The whole Solve call.
    int marginalized = 0;       ///< Keyframes folded into the prior.
    bool converged = false;
    bool hit_cap = false;  ///< Stopped by the iteration or time cap.
    bool covariance_ok = false;
    std::string message;  ///< Why Solve failed, or Ceres' termination message.

    std::string BriefReport() const;
  };

  /// Counts since construction.
  struct Statistics {
    int keyframes = 0;  ///< Created.
    int marginalized = 0;
    int solves = 0;
    int imu_rejected = 0;    ///< Non-finite or not after the previous stamp.
    int mocap_rejected = 0;  ///< Likewise.
    int depth_rejected = 0;
    int mocap_factors = 0;
    int depth_factors = 0;
    /// Samples before the first keyframe or older than the window's oldest
    /// keyframe when they could be attached.
    int mocap_unused = 0;
    int depth_unused = 0;
  };

  /// Aborts on invalid options (a programmer error: check IsValid first).
  explicit WindowEstimator(const Options& options);
  ~WindowEstimator();
  WindowEstimator(const WindowEstimator&) = delete;
  WindowEstimator& operator=(const WindowEstimator&) = delete;

  /// Samples as they arrive; stamps increasing per stream (a sample not after
  /// the previous one of its stream, or non-finite, is counted and dropped).
  /// Keyframes are created on the IMU's instants from the first motion-capture
  /// sample's true instant on.
  void Push(const ImuSample& sample);
  void Push(const MocapSample& sample);
  void Push(const DepthSample& sample);

  /// True when a keyframe was created since the last Solve.
  bool SolveDue() const;

  /// Attaches the measurements that the IMU now covers, solves the window,
  /// then marginalizes the keyframes beyond its length. False with
  /// summary->message when there is no keyframe yet or Ceres fails (the
  /// estimate is then left as it was); a solve stopped by a cap returns true.
  bool Solve(Summary* summary);

  /// The newest keyframe propagated by the IMU to the newest IMU sample, and
  /// the covariance of its perturbation (φ, δp): R_WB = Exp(φ) R̂_WB (φ in W,
  /// rad), p_WB = p̂_WB + δp (m) — the keyframe's marginal covariance of the
  /// last Solve propagated with the preintegration noise and the bias walk,
  /// across the keyframes created since too (zero before the first Solve or
  /// without compute_covariance). `cov` may be null. False
  /// before the first keyframe.
  bool LatestPose(Eigen::Isometry3d* X_WB, Eigen::Matrix<double, 6, 6>* cov,
                  int64_t* stamp_ns = nullptr) const;

  /// The keyframes in the window, 0 the oldest.
  int num_keyframes() const;
  KeyframeState keyframe(int index) const;

  const Statistics& statistics() const;
  const Options& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace feeler::estimation
