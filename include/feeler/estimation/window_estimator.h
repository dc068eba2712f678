// Sliding-window estimator of the body state and the wall: the online
// counterpart of the BatchSmoother, with the same keyframes (X_WB, v_WB, IMU
// biases at a fixed interval on the IMU's sample instants) and the same
// factors (IMU preintegration, bias random walk, motion capture through the
// lever arm at stamp − latency with a Huber loss, depth, and with a rod model
// the tip contacts on wall patches), over the newest `window_keyframes`
// keyframes only.
//
// Wall patches. A contact (Push(ContactMeasurement)) joins a patch of a
// WallPatchMap (association as in the BatchSmoother, without merging: a
// patch's parameters live in the window and in the prior) and becomes a
// contact factor on the keyframe before its instant and the patch (n on the
// unit sphere, d). A new patch enters with the prior on its normal from its
// contacts' force directions (re-made as contacts join it, until it is folded
// into the marginalization prior). A patch is in the window while a keyframe
// of the window has a contact on it.
//
// Marginalization. When the window holds more keyframes than its length, the
// oldest one and every factor touching it (its motion-capture, depth and
// contact factors, the IMU and bias-walk factors to the next keyframe, the
// previous prior, and the normal priors of its patches) are linearised at the
// current estimate; the Gauss–Newton system H δx = −b over (dropped, kept)
// tangent coordinates is reduced by the Schur complement to the kept states,
// H* = H_kk − H_kd H_dd⁻¹ H_dk and b* = b_k − H_kd H_dd⁻¹ b_d, and written as
// the Gaussian prior
//
//   r = S (x ⊟ x0) + r0,   Sᵀ S = H*,  Sᵀ r0 = b*
//
// (S = Λ^½ Vᵀ of H*'s eigen-decomposition, eigenvalues below 1e-9 of the largest
// dropped; Lᵀ of its Cholesky factor if none is). x0, the estimate then, is frozen:
// first-estimate Jacobians. The kept states are the next keyframe and the
// patches of the system that a later keyframe still touches; the patches
// that no keyframe of the window touches any more are marginalized with the
// keyframe and leave the window: they stay in the map (Patches()) with their
// marginal covariance of the last Solve. A contact on a patch that left
// re-activates it with a Gaussian prior at its estimate and that covariance
// (its correlation with the past poses is lost there). Quaternion
// differences are taken in the tangent space of Ceres' quaternion manifold,
// ½ Log(q q0⁻¹) (common::so3::Log); unit normals in the sphere manifold's.
//
// The Ceres problem persists across solves: keyframes, patches and factors
// are added as they arrive and removed with the states they touch when they
// are marginalized. Each Solve is Dogleg, SPARSE_NORMAL_CHOLESKY (Eigen's), capped at
// `max_iterations` and `max_solve_time_s`, converged at a relative cost change of 1e-6 or
// at a rejected step that promised < 0.01 (½ χ²); factors keep their last two points'
// evaluations. Then the marginal covariances (oldest, newest keyframe, patches) from H.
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
// sample. Push of an IMU, motion-capture or depth sample allocates only when
// it creates a keyframe (its IMU factors and blocks) once the buffers have
// reached their steady size; Solve allocates (factors, Ceres' per-solve
// structures).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/estimation/batch_smoother.h"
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
    /// Caps of one Solve. The time cap is checked after each iteration, the
    /// first included, so a solve always takes its first step and can run
    /// past the cap by one iteration (≈ 0.6 ms median on pool_wall).
    int max_iterations = 10;
    double max_solve_time_s = 0.004;
    /// Compute the marginal covariances (newest and oldest keyframe,
    /// patches) after each Solve.
    bool compute_covariance = true;
    /// The contact factors' model and noise and the patches, as the
    /// BatchSmoother's (no rod: contacts are counted as unused).
    BatchSmoother::Options::Contact contact;

    /// Mocap-free operation (reconstruct --poses free). A wall n_W·x = d_m
    /// (n_W unit, out of the wall, in W; x a point of its surface, m).
    struct FixedPlane {
      Eigen::Vector3d n_W = Eigen::Vector3d::UnitX();
      double d_m = 0.0;
      double offset_std_m = 0.0;  ///< The wall's own σ, for the gate.
    };
    /// When not empty, every contact is in the body frame B at its instant
    /// (p_WC and normal_W localised with the identity pose): it is placed in
    /// W with its keyframe's pose propagated to that instant and gets a
    /// point-to-plane factor on that keyframe (robust as the contacts are)
    /// against the nearest of these walls whose normal is within
    /// contact.patches.normal_gate_rad of the contact's and whose distance is
    /// within fixed_plane_gate_m. The walls are constants and no patch is
    /// made; a contact near none is counted as unused.
    /// With fixed_plane_gate_sigmas > 0 the distance gate is also
    /// Mahalanobis: a contact is within it when its distance is within
    /// fixed_plane_gate_sigmas σ, σ² that of the distance from the newest
    /// keyframe's pose covariance (attitude and position) plus the
    /// contact's (its localisation covariance) and the wall's; the gate is
    /// never narrower than fixed_plane_gate_m. Among the walls in the gates the
    /// contact goes to the one nearest in σ.
    std::vector<FixedPlane> fixed_planes;
    double fixed_plane_gate_m = 0.05;
    double fixed_plane_gate_sigmas = 0.0;
    /// The velocity in W as a first-order Gauss–Markov process between
    /// consecutive keyframes, of stationary σ (m/s; 0: off) and time constant
    /// (s): a motion prior that bounds the velocity where nothing measures it
    /// (mocap-free, along a wall).
    double velocity_gauss_markov_std_m_s = 0.0;
    double velocity_gauss_markov_time_s = 10.0;

    /// The sensors' values from the system config (sensors.imu, .mocap,
    /// .depth), the rod and the contact noise (BatchSmoother's); the rest at
    /// their defaults.
    static Options FromConfig(const config::SystemConfig& system);
    /// False with `*error` naming the first field out of range.
    bool IsValid(std::string* error) const;
  };

  /// One Solve.
  struct Summary {
    int keyframes = 0;  ///< In the window during the solve.
    int mocap_factors = 0;
    int depth_factors = 0;
    int contact_factors = 0;
    int patches = 0;         ///< In the window during the solve.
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
    int contact_factors = 0;
    /// Non-finite, without a rod model, or older than the window's oldest
    /// keyframe when they could be attached.
    int contacts_unused = 0;
    int patches = 0;  ///< Created.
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
  /// A tip contact (t_ns on the IMU clock, in time order); attached when the
  /// IMU covers its instant. Allocates (the patch map, the factor).
  void Push(const ContactMeasurement& contact);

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

  /// The keyframes marginalized by the last Solve, oldest first, each with
  /// its state at marginalization and the marginal covariance of its pose
  /// from that Solve's window (smoothed by the keyframes after it; zero
  /// without compute_covariance or when it failed).
  const std::vector<BatchSmoother::KeyframeEstimate>& marginalized() const;

  /// Every patch created, in creation order: the plane as estimated (in the
  /// window, or when it left it), the centroid and extent of its contacts,
  /// and the covariance over (δn₁, δn₂, δd) as WallPatch's — the marginal of
  /// the last Solve that held it (the contacts' fit before its first solve).
  std::vector<WallPatch> Patches() const;

  const Statistics& statistics() const;
  const Options& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace feeler::estimation
