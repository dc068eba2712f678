// Mocap-free batch smoothing (issue 14, item 3): the body trajectory from the
// IMU, the depth sensor and the wall contacts, with the motion capture of the
// first seconds only (the start pose: W stays the motion capture's frame).
//
// The contacts are given in the body frame (each ContactMeasurement's p_WC,
// cov_W and normal_W are in B: localised with the identity pose), because no
// pose is known to place them in W before the solve. The smoother grows its
// horizon: a BatchSmoother over [start, T] (IMU, depth, the start's motion
// capture, the contacts up to T), the contacts up to T + step placed in W
// with that solution (propagated by the IMU past T) for the association with
// the wall planes, then the next solve over [start, T + step] initialised
// from the previous one (BatchSmoother::Options::initial_state), until the
// end of the log. The wall patches are one plane per wall (a patch radius of
// 1 km): a patch per 0.1 m would let each patch's offset absorb the drift
// that the plane is there to bound.
//
// What the contacts observe (SYSTEM.md §7): a contact fixes the tip's
// distance to its plane, i.e. one combination of the body's wall-normal
// position and its yaw relative to the wall (∂x_t/∂φ = −h sin φ − L sin α,
// α the chord's direction). At a constant standoff α hardly changes and the
// two are told apart only through the IMU: a yaw error δφ turns the measured
// along-wall accelerations into a wall-normal one, so at each turnaround the
// wall-normal velocity would jump by δφ·Δv, which the contacts see. The
// along-wall position is not observed by one plane: its covariance grows as
// the IMU's, and the reported σ shows it. Two planes (a corner) observe both
// horizontal directions.
//
// Offline; allocates. Not thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "feeler/estimation/batch_smoother.h"

namespace feeler::estimation {

class FreeSmoother {
 public:
  struct Options {
    /// The solver, the sensors' noise and the contact model; its patches'
    /// radius, compute_covariance and initial_state are set by the smoother.
    BatchSmoother::Options batch;
    /// Motion capture used from its first sample for this long (s, true
    /// time); later samples are dropped.
    double mocap_start_s = 5.0;
    /// The horizon grows by this much per solve (s). 10 s lets the IMU's
    /// prediction drift past the association gate (pool_wall_long, 60 s:
    /// four planes and 5.8° of yaw, against one plane at 5 s).
    double step_s = 5.0;
    /// Added isotropically to a contact's covariance for the association
    /// (m): the pose's error at the newest part of the horizon.
    double association_std_m = 0.02;
    /// The wall planes' radius (m): one plane per wall.
    double plane_radius_m = 1e3;
    /// σ of a plane's normal about its contacts' force direction (rad). A
    /// tilt of the plane about the along-wall axis is a wall-normal drift
    /// proportional to depth, which the IMU sees only at the depth changes'
    /// accelerations: vertical_std_rad bounds it.
    double normal_prior_std_rad = 0.1;
    /// σ of the prior that a wall is vertical (rad, BatchSmoother::Options::
    /// patch_vertical_std_rad): the pool's walls are.
    double vertical_std_rad = 0.005;
    /// The ROV's velocity through still water as a Gauss–Markov process
    /// (BatchSmoother::Options::velocity_gauss_markov_*): σ (m/s), τ (s).
    /// Without it a tilt left by the start's gyro bias leaks gravity into
    /// the along-wall position as g·δb·t³/6 (tens of metres in a minute).
    double velocity_std_m_s = 0.1;
    double velocity_time_s = 10.0;
    /// Covariance of the final solve: ceres::Covariance over every factor
    /// (kCeresSparseQr, the contacts' information included), or the
    /// block-tridiagonal recursion without the contacts (the IMU's alone).
    BatchSmoother::Options::CovarianceMethod covariance_method =
        BatchSmoother::Options::CovarianceMethod::kCeresSparseQr;

    bool IsValid(std::string* error) const;
  };

  /// One solve of the growing horizon.
  struct Step {
    double horizon_s = 0.0;  ///< End of the horizon, since the first IMU sample.
    int contacts = 0, patches = 0, iterations = 0;
    double final_cost = 0.0;
    bool converged = false;
  };

  struct Summary {
    std::vector<Step> steps;
    int solves = 0;
    int mocap_used = 0;
    int mocap_dropped = 0;        ///< Samples after mocap_start_s.
    BatchSmoother::Summary last;  ///< The final solve's.
    double seconds = 0.0;         ///< All solves.
    std::string message;
  };

  explicit FreeSmoother(const Options& options);

  /// Solves over `input` (streams sorted by stamp, contacts in B). False with
  /// summary->message when a solve fails; the smoother then serves nothing.
  bool Solve(const SmootherInput& input, Summary* summary);

  /// The final solve (poses, covariances, patches); null before a
  /// successful Solve. Ownership passes to the caller.
  std::unique_ptr<BatchSmoother> TakeSmoother();

 private:
  Options options_;
  std::unique_ptr<BatchSmoother> smoother_;
};

}  // namespace feeler::estimation
