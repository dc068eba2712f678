// Batch smoother of the body trajectory over a whole log: keyframe states
// X_WB, v_WB and the IMU biases (estimation_types.h), at a fixed interval on
// the IMU's clock, fused from
//   - IMU preintegration between consecutive keyframes (Forster et al. 2017,
//     imu_preintegration.h) and the bias random walk between them;
//   - every motion-capture pose, at its true instant stamp − latency, through
//     the lever arm p_BM, on the keyframe before it propagated by the IMU, with
//     a Huber loss of scale `mocap_huber_scale` on the whitened 6-residual
//     (‖r‖ in standard deviations; default 4: χ²₆ exceeds 16 with
//     probability 0.3 %, so inliers are untouched);
//   - every depth sample (−z_WB), likewise propagated;
//   - with contacts (SmootherInput::contacts) and a rod model
//     (Options::contact.rod): wall patches (wall_patches.h) made from the
//     contacts by association and merging, each a landmark (n on the unit
//     sphere, d) with a prior on n from the contact normals, and one contact
//     factor per tip contact: the tip-sphere centre at the frame's true
//     instant (keyframe before, propagated by the IMU) at distance r outside
//     its patch, through the templated measurement model by automatic
//     differentiation, with a Huber loss of scale contact.huber_scale on the
//     whitened residual (default 3 σ).
// The residuals are written out in src/estimation/factors.h. Solved by Ceres'
// Levenberg–Marquardt with SPARSE_NORMAL_CHOLESKY (SuiteSparse); then the
// marginal covariance of each keyframe pose by ceres::Covariance, or by the
// block-tridiagonal recursion (Options::covariance_method: the same marginals,
// ~35× faster on the 70 s pool_wall: 0.17 s against 6 s).
//
// Poses between keyframes (PoseAt) are the previous keyframe's propagated by
// the IMU with its estimated bias. Occlusions of the motion capture are
// bridged by the IMU (and depth).
//
// Usage:
//   BatchSmoother smoother(BatchSmoother::Options::FromConfig(system));
//   SmootherInput in;  ReadSmootherInput("log_dir", &in, &error);
//   BatchSmoother::Summary summary;
//   if (smoother.Solve(in, &summary)) smoother.PoseAt(stamp_ns, &X_WB);
//
// Not thread-safe. Solve allocates (offline use).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/estimation/calibration.h"
#include "feeler/estimation/estimation_types.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/estimation/measurement_noise.h"
#include "feeler/estimation/wall_patches.h"
#include "feeler/io/log_source.h"
#include "feeler/model/rod.h"

namespace feeler::contact {
struct FrameResult;
}  // namespace feeler::contact

namespace feeler::estimation {

/// One tip contact as the contact localiser measured it.
struct ContactMeasurement {
  int64_t t_ns = 0;      ///< The haptic frame's true sampling instant (IMU clock).
  double theta_rad = 0;  ///< Motor angle θ.
  double psi_rad = 0;    ///< Deflection ψ = Γ / c.
  int tap = -1;          ///< Tap index (merging runs at each new tap).
  /// The localised contact point, its covariance and the wall normal (unit or
  /// zero), for the association with a patch.
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov_W = Eigen::Matrix3d::Zero();
  Eigen::Vector3d normal_W = Eigen::Vector3d::Zero();
};

/// The tip contact of a localised frame (contact::LogLocaliser's callback):
/// false, leaving *c alone, for a frame out of contact, without a pose, or a
/// shaft contact (the contact factor models the tip sphere only).
bool ContactFromFrame(const contact::FrameResult& f, ContactMeasurement* c);

/// The samples a smoother reads, each sorted by stamp.
struct SmootherInput {
  std::vector<ImuSample> imu;
  std::vector<MocapSample> mocap;
  std::vector<DepthSample> depth;
  /// Optional: tip contacts in time order (estimated jointly with patches).
  std::vector<ContactMeasurement> contacts;
  /// Optional: the contacts when they are still being produced (a
  /// localisation pass in another thread): Solve calls it once, after the
  /// IMU, motion-capture and depth factors are built, and takes the
  /// contacts it returns (in time order) in place of `contacts`. An
  /// exception it throws leaves Solve (nothing is solved).
  std::function<std::vector<ContactMeasurement>()> pending_contacts;
};

/// Reads the IMU, motion-capture and depth streams of a log (directory or bag,
/// io::OpenLog). False with a one-line `*error` for an unreadable log.
bool ReadSmootherInput(const std::string& log_path, SmootherInput* input,
                       std::string* error);
/// The same with the topics of a bag.
bool ReadSmootherInput(const std::string& log_path, const io::BagTopics& topics,
                       SmootherInput* input, std::string* error);

class BatchSmoother {
 public:
  /// The sensors' noise (MeasurementNoise) and the solver's settings.
  struct Options : MeasurementNoise {
    /// Time between keyframes (s), on the IMU's sample instants.
    double keyframe_interval_s = 0.05;
    int max_iterations = 50;
    /// The solve stops at this relative cost change in an iteration (Ceres'
    /// function_tolerance; its default is 1e-6). 1e-4: on the 70 s
    /// pool_wall (cost 2.2e4 over 5e4 residuals) a change of ~2, far below
    /// the cost's spread; 6 iterations instead of 18, trajectory, contact
    /// and map RMS within 0.2 µm, 0.2 µm and 1.2 µm of the converged ones.
    double function_tolerance = 1e-4;
    /// Also stop after a successful step when the next one is predicted to
    /// change the cost by less than function_tolerance: Gauss–Newton near
    /// the minimum shrinks its steps at a steady rate, the cost decrease of
    /// a step being ½ δᵀHδ, so the next decrease is about the last one times
    /// its ratio to the one before, ΔF_k² / ΔF_{k−1}. Stops when that is
    /// below function_tolerance × cost with a safety factor of 10 (the ratio
    /// may grow by that much before the prediction fails). Ceres, without
    /// it, computes that next step (a linear solve and a cost evaluation) to
    /// find its change below the tolerance and then discards it, so the
    /// estimate is the same: on the 1 h pool_wall and the 70 s pool_wall,
    /// corner and pillar (seeds 1-3) 2 linear solves instead of 3, the same
    /// final cost and trajectory bit for bit. With self-calibration states
    /// too, except when they stop in σ units (calibration_stop_sigma > 0),
    /// and there only once the last step's cost change is itself within 10×
    /// the tolerance's share: after a large first step the one-ratio
    /// prediction called slow tails converged (calib_encoder_mirror 180 s,
    /// 3 ticks, seeds 1 and 3: the last pass 2 and 1 iterations early, σ
    /// 0.140 -> 0.114 and 0.130 -> 0.121 mrad).
    bool stop_on_predicted_decrease = true;
    /// Levenberg–Marquardt's first trust region (Ceres'
    /// initial_trust_region_radius, its default 1e4). The initial guess (the
    /// motion capture's poses, the IMU's velocities) lies where the problem
    /// is quadratic: every step's ratio of actual to predicted cost decrease
    /// is 1.00, so 1e4 only damps the first steps (the radius triples per
    /// iteration). 1e8: Gauss–Newton's step from the first iteration; on
    /// the 1 h pool_wall 5 -> 2 iterations (final cost 1151940.6 ->
    /// 1151936.9), on the 70 s pool_wall, corner and pillar (seeds 1-3) 3-4 ->
    /// 2, final costs within 2e-5 relative (7 of 9 lower). A step that fails
    /// shrinks the radius as before.
    double initial_trust_region_radius = 1e8;
    /// With calibration states (calibration.Any()) and > 0: stop when the
    /// steps still to come, predicted from the last two (Gauss–Newton's
    /// linear contraction), move no state by more than this many of its
    /// marginal σ (bounded by the step's model decrease, SigmaStepStop in
    /// batch_smoother.cc); function_tolerance is then not used. 0: Ceres'
    /// relative function tolerance. Off: on the 40 s calib_wall (all five
    /// states) the contact solve's steps contract by ≈ 0.93 per iteration
    /// (Ceres' ratio of actual to model decrease ≈ 1.9 throughout), so at
    /// 1e-6 its last step is 0.12 σ but the predicted rest 1.5 σ, and 0.1 σ
    /// takes 40 iterations instead of 17.
    double calibration_stop_sigma = 0.0;
    int num_threads = 1;
    /// Hand each keyframe's stacked motion-capture and depth residuals to
    /// the solver as their Gauss–Newton square root (16 rows for the ~62 of
    /// a 0.1 s keyframe: the same cost, gradient, normal equations and
    /// covariances, to rounding). Off: the stacks as they are (a reference
    /// for tests).
    bool compress_keyframe_measurements = true;
    /// Compute the marginal pose covariances after the solve.
    bool compute_covariance = true;
    /// How: ceres::Covariance (SPARSE_QR), or the block-tridiagonal
    /// recursion over the keyframes' information matrix (the same marginals
    /// without contacts; with contacts it uses the IMU, mocap and depth
    /// factors only, which couple consecutive keyframes: conservative, the
    /// contacts add information
    /// to rounding: every factor touches one keyframe or two consecutive ones,
    /// so JᵀJ is block tridiagonal in time and its inverse's diagonal blocks
    /// follow from one forward and one backward pass of 15×15 blocks, O(N)).
    enum class CovarianceMethod { kCeresSparseQr, kBlockTridiagonal };
    CovarianceMethod covariance_method = CovarianceMethod::kCeresSparseQr;

    /// The contact factors' model and noise.
    struct Contact {
      /// The rod (measurement model, tip radius); null: contacts are ignored.
      std::shared_ptr<const model::RodStatics> rod;
      Eigen::Vector3d p_BA_m = Eigen::Vector3d::Zero();  ///< Motor axis in B.
      double theta_var_rad2 = 0.0;     ///< Encoder (and backlash) variance.
      double psi_var_rad2 = 0.0;       ///< (σ_Γ / c)².
      double stiffness_rel_var = 0.0;  ///< Adds ψ² times this to var ψ.
      double time_offset_var_s2 = 0.0;
      /// Huber scale on the whitened contact residual (σ); 0: none.
      double huber_scale = 3.0;
      /// Association and patch size; model_std_m is also the contact
      /// factor's unmodelled error.
      WallPatchMap::Options patches;
      /// Hold the normal of a patch touched along one line (fit's tilt σ >
      /// 0.03 rad) at its contact normals' mean. Off by default: on pool_wall
      /// it brings the iterations from 35 to 6 and every patch normal within
      /// 1.5° of the wall's, but the force direction's error then pulls the
      /// poses (trajectory RMS 0.247 against 0.214 mm).
      bool hold_line_patch_normals = false;
      /// Hold the normal of a point-like patch (its contacts add less than a
      /// quarter of the prior's tilt information about their best-spread
      /// axis, TiltFloorStd: many contacts on one spot) at its contact
      /// normals' mean. On: the 1 h pool_wall's station-keeping patches no
      /// longer turn off the wall (23-58° at 8 iterations with the offsets at
      /// W's origin, to ~±z at 24 with them at the centres; held: 5, no
      /// rejected step).
      bool hold_point_patch_normals = true;
      /// Hold only the turn of a line patch's normal (as
      /// hold_line_patch_normals chooses them) about its line of contacts:
      /// the normal keeps its start's turn (the fit to the localised
      /// contacts with the normal prior) and tilts only about the in-plane
      /// axis across the line, which sets the plane's slope along it. The
      /// turn is nearly free (the contacts' spread across the line is about
      /// their scatter along the normal) and is what a solve at a tight
      /// tolerance converges slowly along (docs/calibration.md). Ignored
      /// where hold_line_patch_normals holds the whole normal.
      bool hold_line_patch_turn = false;
    };
    Contact contact;

    /// Self-calibration states (calibration.h); all off by default. With the
    /// lever arm on, the mocap factors take p_BM from its block (prior mean
    /// p_BM_m); the contact states replace the contact factor with
    /// CalibratedContactFactor (src/estimation/calibration_factors.h).
    CalibrationOptions calibration;

    /// The sensors' values from the system config (sensors.imu, .mocap,
    /// .depth), the rod and the contact noise (as the contact localiser's);
    /// the rest at their defaults.
    static Options FromConfig(const config::SystemConfig& system);
    /// The settings of a solve with the `calibration` states chosen (what
    /// `reconstruct --calibrate` and its benchmark run): line patches'
    /// normals held with the stiffness but not the encoder zero, and
    /// otherwise their turn about their line (hold_line_patch_turn). Nothing
    /// changes without a state.
    void ApplyCalibrationSolveSettings();
    /// False with `*error` naming the first field out of range.
    bool IsValid(std::string* error) const;
  };

  struct Summary {
    int keyframes = 0;
    int imu_samples = 0;
    int mocap_factors = 0;
    int depth_factors = 0;
    int mocap_unused = 0;  ///< Samples before the first keyframe or after the IMU.
    int depth_unused = 0;
    int contact_factors = 0;
    int contacts_unused = 0;  ///< Outside the keyframes' span.
    int patches = 0;
    int patch_merges = 0;
    /// Patches whose normal is held at the contact normals' mean, offset
    /// estimated: point-like ones (hold_point_patch_normals) and, with
    /// hold_line_patch_normals, those touched along one line only (fit's
    /// tilt σ > 0.03 rad).
    int patches_held = 0;
    /// Line patches whose normal's turn about their line is held
    /// (hold_line_patch_turn).
    int patch_turns_held = 0;
    int iterations = 0;
    double initial_cost = 0.0;
    double final_cost = 0.0;
    double build_time_s = 0.0;  ///< Preintegration and problem construction.
    double solve_time_s = 0.0;
    /// solve_time_s split as Ceres times it: problem preprocessing (and
    /// postprocessing), residual and Jacobian evaluation, the linear solves;
    /// with the linear solves' and Jacobian evaluations' counts, so that
    /// solves of different iteration counts compare per iteration.
    double preprocess_time_s = 0.0;
    double evaluation_time_s = 0.0;
    double jacobian_time_s = 0.0;
    double linear_solver_time_s = 0.0;
    int linear_solves = 0;
    int jacobian_evaluations = 0;
    /// With calibration states: the last successful step's bound on any
    /// state's move in its σ (√(2 × model decrease)), the steps' contraction
    /// and the bound on what was left (−1: not reached).
    double last_step_sigma = -1.0;
    double step_contraction = -1.0;
    double rest_sigma = -1.0;
    double covariance_time_s = 0.0;
    bool converged = false;
    bool covariance_ok = false;
    std::string message;  ///< Why Solve failed, or Ceres' termination message.
    /// The calibration states' estimates, σ and observability (empty when
    /// none is on).
    CalibrationResult calibration;

    std::string BriefReport() const;
  };

  /// A solved keyframe with the marginal covariance of its pose, over the
  /// perturbation (φ, δp): R_WB = Exp(φ) R̂_WB (φ in W, rad), p_WB = p̂_WB + δp (m).
  struct KeyframeEstimate {
    KeyframeState state;
    Eigen::Matrix<double, 6, 6> pose_covariance = Eigen::Matrix<double, 6, 6>::Zero();
  };

  /// Aborts on invalid options (a programmer error: check IsValid first).
  explicit BatchSmoother(const Options& options);
  ~BatchSmoother();
  BatchSmoother(const BatchSmoother&) = delete;
  BatchSmoother& operator=(const BatchSmoother&) = delete;

  /// Solves over the samples of `input` (each stream sorted by stamp).
  /// False with summary->message when there are fewer than two IMU samples,
  /// no motion-capture sample inside the IMU's span, or a non-finite sample;
  /// a solve that stops without convergence returns true with
  /// `converged` false.
  bool Solve(const SmootherInput& input, Summary* summary);

  /// Takes keyframes estimated elsewhere (a sliding window's, each as it
  /// last was in the window) and the IMU samples (sorted) in place of a
  /// Solve, so that PoseAt and PoseEstimateAt serve them. False, leaving the
  /// smoother empty, with fewer than one keyframe or unsorted stamps.
  bool SetKeyframes(std::vector<ImuSample> imu, std::vector<KeyframeEstimate> keyframes);

  /// The keyframes of the last successful Solve, in time order.
  const std::vector<KeyframeEstimate>& keyframes() const;
  /// The wall patches of the last Solve with contacts (planes as solved,
  /// covariance of the fit to the contacts), and the patch of every input
  /// contact (−1: unused).
  const std::vector<WallPatch>& patches() const;
  const std::vector<int>& contact_patches() const;

  /// The body pose at `stamp_ns` (IMU clock = true time): the keyframe at or
  /// before it, propagated by the IMU. False outside [first keyframe, last
  /// IMU sample] or before a successful Solve.
  bool PoseAt(int64_t stamp_ns, Eigen::Isometry3d* X_WB) const;

  /// The body pose at `stamp_ns` as the contact localiser takes it: pose as
  /// PoseAt, v_WB propagated by the IMU, w_WB = R_WB (ω_B − b_g) with ω_B the
  /// gyro interpolated at the stamp, and the covariances cov_p (W) and
  /// cov_rot (B, right perturbation) from the marginal pose covariances of
  /// the keyframes either side, interpolated linearly in time (between
  /// keyframes the motion capture constrains the propagated pose as it does
  /// at them; zero when no covariance was computed). False as PoseAt.
  bool PoseEstimateAt(int64_t stamp_ns, contact::PoseEstimate* out) const;

 private:
  // The pose and velocity at stamp_ns and the index of the keyframe before it.
  bool Propagate(int64_t stamp_ns, Eigen::Matrix3d* R_WB, Eigen::Vector3d* p_WB,
                 Eigen::Vector3d* v_WB, size_t* keyframe) const;

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace feeler::estimation
